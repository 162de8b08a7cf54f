"""Start values and parameters: from SSP bindings, run-time sets and ``--set`` overrides to typed FMU values.

The layers, applied in this order (a later layer overrides an earlier one for
the same variable):

1. the SSD's component-level parameter bindings (in document order),
2. the SSD's system-level parameter bindings (SSP: a higher level takes
   precedence over a lower one),
3. run-time parameter sets (``parameter_set=``: a set name, an ``.ssv`` path or a
   ``{"component.variable": value}`` dict), in the order given,
4. ``start_values={"component.variable": value}`` (the CLI's ``--set``),
5. the connections from system parameter connectors (``k_cref -> addP.k1``): a
   parameter they feed takes the connector's value, whatever the layers above
   gave it directly (that value has no effect, and a warning says so).

Any layer may give a value to a system's parameter connector, by its
hierarchical name (``k_cref``, ``Sub.K``); the last one is the connector's value.

Names from the SSD that match no variable are ignored, as SSP prescribes, but
reported (and refused with ``strict=True``); names given at run time that match
nothing raise :class:`~cosim.errors.ParameterBindingError` naming the component
and variable and listing close matches. Values are converted to the variable's
FMI type; strings (from a command line) are parsed. A Real parameter whose unit
differs from the variable's is refused: no unit is converted implicitly.
"""
from __future__ import annotations

import logging
import math
import numbers
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from cosim.errors import close_matches
from cosim.master.coupling import _fmu_unit, variable_unit
from cosim.errors import ParameterBindingError
from cosim.fmi.components import why_not_carried
from cosim.ssp import ParameterAssignment, ParameterSet, SystemStructure, split_hierarchical_name

__all__ = ["ResolvedValue", "resolve_values", "convert_value", "settable", "assignments_from_mapping",
           "assignments_from_sets", "parse_set_options", "start_value_problems"]

_log = logging.getLogger("cosim.master.parameters")


@dataclass
class ResolvedValue:
    """A value ready to be set: target, converted value, and where it came from."""

    component: Optional[str]  # None: a system connector
    variable: Any  # fmpy ModelVariable, or the system connector name
    value: Any
    origin: str
    #: for a parameter that a system's parameter connector feeds: the connection that sets it (``"k -> gain.k"``)
    connection: Optional[str] = None


def settable(variable) -> bool:
    """True if FMI 2.0 allows setting the variable before initialization.

    SSP's rule for FMI 2.0: ``variability != "constant"`` and ``initial`` exact or
    approx; inputs (which carry a start value and no ``initial``) qualify too.
    """
    if variable.variability == "constant":
        return False
    if variable.causality in ("input", "parameter"):
        return True
    return variable.initial in ("exact", "approx")


_TRUE = {"true", "1", "yes", "on"}
_FALSE = {"false", "0", "no", "off"}


def convert_value(value: Any, target_type: str, source_type: Optional[str] = None,
                  parse_strings: bool = True) -> Any:
    """Convert a value to an FMI type (``Real``, ``Integer``, ``Enumeration``, ``Boolean``, ``String``).

    Parameters
    ----------
    value : object
        The value (Python number, bool, or string).
    target_type : str
        The FMU variable's type.
    source_type : str, optional
        The SSP type the value was declared with (``.ssv``); ``None`` for Python values.
    parse_strings : bool
        Parse strings into numbers/booleans (command-line values).

    Returns
    -------
    object
        ``float``, ``int``, ``bool`` or ``str``.

    Raises
    ------
    ValueError
        If the value cannot represent the type exactly (e.g. 1.5 for an Integer).
    """
    if source_type == "String" and target_type != "String":
        raise ValueError(f"a String value cannot set a {target_type} variable")
    if isinstance(value, str) and target_type != "String":
        if not parse_strings:
            raise ValueError(f"a string cannot set a {target_type} variable")
        s = value.strip()
        if target_type == "Boolean":
            if s.lower() in _TRUE:
                return True
            if s.lower() in _FALSE:
                return False
            raise ValueError(f"{value!r} is not a Boolean (true/false/1/0)")
        value = float(s) if target_type == "Real" else _parse_int(s)
    is_bool = isinstance(value, bool) or getattr(getattr(value, "dtype", None), "kind", None) == "b"
    if target_type == "Real":
        if is_bool or source_type == "Boolean":
            raise ValueError("a Boolean value cannot set a Real variable")
        if not isinstance(value, numbers.Real):
            raise ValueError(f"{value!r} is not a number")
        try:
            return float(value)
        except OverflowError:  # an int beyond the double range
            raise ValueError(f"{_short(value)} is too large for a Real (a double: |x| < 1.8e308)") from None
    if target_type in ("Integer", "Enumeration"):
        if is_bool or source_type == "Boolean":
            raise ValueError(f"a Boolean value cannot set an {target_type} variable")
        if isinstance(value, numbers.Integral):
            return _int32(int(value), target_type)
        if isinstance(value, numbers.Real) and math.isfinite(value) and float(value).is_integer():
            return _int32(int(value), target_type)
        raise ValueError(f"{_short(value)} is not an integer")
    if target_type == "Boolean":
        if isinstance(value, bool) or getattr(getattr(value, "dtype", None), "kind", None) == "b":
            return bool(value)
        if isinstance(value, numbers.Integral) and int(value) in (0, 1):
            return bool(value)
        raise ValueError(f"{value!r} is not a Boolean")
    if target_type == "String":
        if not isinstance(value, str):
            raise ValueError(f"{value!r} is not a string")
        return value
    raise ValueError(f"variables of type {target_type} cannot be set")


#: the range of FMI 2.0's fmi2Integer (a C int)
INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1


def _int32(value: int, target_type: str) -> int:
    """``value`` if an fmi2Integer holds it (ctypes would wrap it silently), else ValueError."""
    if not INT32_MIN <= value <= INT32_MAX:
        raise ValueError(f"{_short(value)} is outside the 32-bit range of an FMI {target_type} "
                         f"({INT32_MIN} .. {INT32_MAX})")
    return value


def _short(value: Any) -> str:
    """``repr(value)``, shortened for messages (a 400-digit number stays readable)."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}...{text[-8:]} ({len(text)} characters)"


def _parse_int(s: str) -> int:
    try:
        return int(s)
    except ValueError:
        f = float(s)
        if f.is_integer():
            return int(f)
        raise ValueError(f"{s!r} is not an integer") from None


def start_value_problems(model_description) -> List[str]:
    """Start values of a model description that do not read as their variable's type.

    FMPy (``validate=False``) keeps a start value as the text of the XML attribute;
    the master converts start values when it uses them. One sentence per bad
    variable, naming it, its start value and why.
    """
    problems = []
    for v in model_description.modelVariables:
        if v.start is None or v.type not in ("Real", "Integer", "Enumeration", "Boolean"):
            continue
        try:
            convert_value(v.start, v.type)
        except ValueError as e:
            problems.append(f"variable {v.name!r} has start={v.start!r}, not a valid {v.type}: {e}")
    return problems


def assignments_from_sets(sets: Sequence[ParameterSet], component_names: Sequence[str]) -> List[ParameterAssignment]:
    """Run-time parameter sets as assignments; names are ``component.variable``."""
    out = []
    for ps in sets:
        for p in ps.parameters:
            comp, var = split_hierarchical_name(p.name, component_names)
            out.append(ParameterAssignment(comp, var, p.type, p.value, p.unit,
                                           f"parameter set {ps.name!r} ({ps.origin or 'given'})", from_ssd=False))
    return out


def assignments_from_mapping(values: Optional[Mapping[str, Any]], component_names: Sequence[str],
                             origin: str = "start_values") -> List[ParameterAssignment]:
    """``{"component.variable": value}`` as assignments (types come from the FMU)."""
    out = []
    for name, value in (values or {}).items():
        comp, var = split_hierarchical_name(name, component_names)
        out.append(ParameterAssignment(comp, var, None, value, None, origin, from_ssd=False))
    return out


def _system_connectors(structure: SystemStructure) -> Dict[str, Tuple[int, Any]]:
    """Every system connector by its hierarchical name (``k``, ``Sub.K``), with its system's depth (top: 0)."""
    out: Dict[str, Tuple[int, Any]] = {}

    def walk(system, path: str, depth: int) -> None:
        for c in system.connectors:
            out.setdefault(path + c.name, (depth, c))
        for sub in system.systems:
            walk(sub, path + sub.name + ".", depth + 1)

    walk(structure.nested_system or structure.system, "", 0)
    return out


def resolve_values(structure: SystemStructure, model_descriptions: Mapping[str, Any],
                   assignments: Sequence[ParameterAssignment], strict: bool = False
                   ) -> Tuple[Dict[Tuple[Optional[str], str], ResolvedValue], List[str]]:
    """Check and convert assignments; later ones override earlier ones, connections override both.

    A component parameter that a system's parameter connector feeds through a
    connection (``k_cref -> addP.k1``, at any level of nesting) takes the
    connector's value, through the connection's LinearTransformation, whatever
    order the assignments come in: SSP connections are data flow into their end
    (SSP 1.0.1 and 2.0 section 5.3.2.1: one inbound connection per parameter), and
    the bindings are applied before initialization, where the connection then
    sets the parameter (OMSimulator does the same). A direct value for such a
    parameter has no effect and is reported in ``warnings``, naming where it came
    from and the connection. When several connectors on one chain have values, the
    outermost one's flows in. A connector with no value passes nothing on: the
    parameter keeps its direct value or its start value. A value for a parameter
    connector that feeds nothing is kept for it, with a note.

    Parameters
    ----------
    structure : SystemStructure
        The system (its connectors, and the parameters its parameter connectors
        feed: :attr:`cosim.ssp.System.aliases`).
    model_descriptions : mapping
        ``{component: ModelDescription}``.
    assignments : sequence of ParameterAssignment
        In application order.
    strict : bool
        Refuse SSD binding names that match no variable (SSP says: ignore them).

    Returns
    -------
    values : dict
        ``{(component or None, variable name): ResolvedValue}`` (the last value wins;
        a connected parameter's comes from its connection, ``ResolvedValue.connection``).
    warnings : list of str
        SSD names that matched nothing and were ignored; direct values that a
        connection overrides; values for parameter connectors that feed nothing.

    Raises
    ------
    ParameterBindingError
        A run-time name matches nothing (close matches listed), a variable cannot be
        set, a value does not convert to the variable's type, or units differ.
    """
    variables = {c: {v.name: v for v in md.modelVariables} for c, md in model_descriptions.items()}
    system_connectors = {c.name: c for c in structure.system.connectors}
    connectors = _system_connectors(structure)
    aliases = structure.system.aliases
    all_names = [f"{c}.{n}" for c, vs in variables.items() for n in vs] + list(system_connectors) + \
        [n for n in aliases if n not in system_connectors]
    out: Dict[Tuple[Optional[str], str], ResolvedValue] = {}
    warnings: List[str] = []
    # (component, variable) -> [(parameter connector, transformation from it)]: what the connections feed
    fed: Dict[Tuple[str, str], List[Tuple[str, Any]]] = {}
    for name, targets in aliases.items():
        for comp, var, lt in targets:
            fed.setdefault((comp, var), []).append((name, lt))
    connector_values: Dict[str, Tuple[Any, ParameterAssignment]] = {}
    notes: List[str] = []  # values that set nothing, as SSP allows: reported, not warned about
    direct: Dict[Tuple[str, str], List[ParameterAssignment]] = {}

    def component_value(a: ParameterAssignment) -> Optional[ResolvedValue]:
        """The assignment to a component variable checked and converted; None if ignored (a warning)."""
        v = variables[a.component].get(a.variable)
        if v is None and why_not_carried(model_descriptions[a.component], a.variable):  # refused, strict or not
            raise ParameterBindingError(
                f"{a.origin}: component {a.component!r}: variable {a.variable!r} "
                f"{why_not_carried(model_descriptions[a.component], a.variable)}.",
                component=a.component, variable=a.variable)
        if v is None:
            message = f"{a.origin}: component {a.component!r} has no variable {a.variable!r}."
            hint = close_matches(a.variable, variables[a.component])
            if a.from_ssd and not strict:
                warnings.append(message + (f" Ignored; close matches: {hint}" if hint else " Ignored."))
                return None
            raise ParameterBindingError(message, component=a.component, variable=a.variable, close_matches=hint)
        if not settable(v):
            raise ParameterBindingError(
                f"{a.origin}: {a.component}.{a.variable} cannot be set (causality={v.causality}, "
                f"variability={v.variability}, initial={v.initial}); only parameters, inputs and variables "
                "with initial='exact' or 'approx' can.", component=a.component, variable=a.variable)
        try:
            value = convert_value(a.value, v.type, a.type, parse_strings=not a.from_ssd)
        except ValueError as e:
            raise ParameterBindingError(f"{a.origin}: {a.component}.{a.variable} is {v.type}: {e}",
                                        component=a.component, variable=a.variable) from None
        unit = variable_unit(v)
        origin = a.origin
        if a.unit and unit and a.unit != unit:
            md = model_descriptions[a.component]
            given = a.unit_definition or structure.unit(a.unit) or _fmu_unit(md, a.unit)
            wanted = structure.unit(unit) or _fmu_unit(md, unit)
            where = f"{a.origin}: {a.component}.{a.variable} is in {unit!r} but the value is given in {a.unit!r}"
            if given is not None and wanted is not None:
                if given.exponents != wanted.exponents:
                    raise ParameterBindingError(f"{where}, which is not the same quantity (base-unit exponents "
                                                f"{given.exponents} against {wanted.exponents}).",
                                                component=a.component, variable=a.variable)
                if v.type == "Real" and not given.equivalent(wanted):
                    value = (given.factor * float(value) + given.offset - wanted.offset) / wanted.factor
                    origin = f"{a.origin} (converted from {a.value!r} {a.unit})"
            else:
                missing = " and ".join(repr(n) for n, d in ((a.unit, given), (unit, wanted)) if d is None)
                warnings.append(f"{where}; no definition of {missing} (ssc:Units of the SSD or the parameter set, "
                                "or the FMU's UnitDefinitions), so it is applied unconverted.")
        return ResolvedValue(a.component, v, value, origin)

    for a in assignments:
        if a.component is None:
            if a.variable in system_connectors or a.variable in aliases:
                conn = connectors[a.variable][1] if a.variable in connectors else system_connectors[a.variable]
                try:
                    value = convert_value(a.value, conn.type or "Real", a.type, parse_strings=not a.from_ssd)
                except ValueError as e:
                    raise ParameterBindingError(f"{a.origin}: system connector {a.variable!r}: {e}",
                                                variable=a.variable) from None
                out[(None, a.variable)] = ResolvedValue(None, a.variable, value, a.origin)
                if a.variable in aliases:
                    connector_values[a.variable] = (value, a)
                    if not aliases[a.variable]:
                        notes.append(f"{a.origin}: {a.variable} is a parameter connector connected to no "
                                        f"parameter; the value {a.value!r} is kept for it and sets nothing.")
                continue
            message = (f"{a.origin}: {a.variable!r} names no variable of the system (names are "
                       "'component.variable'; components: " + ", ".join(map(repr, variables)) + ").")
            hint = close_matches(a.variable, all_names)
            if a.from_ssd and not strict:
                warnings.append(message + (f" Ignored; close matches: {hint}" if hint else " Ignored."))
                continue
            raise ParameterBindingError(message, variable=a.variable, close_matches=hint)
        rv = component_value(a)
        if rv is not None:
            out[(a.component, a.variable)] = rv
            if (a.component, a.variable) in fed:
                direct.setdefault((a.component, a.variable), []).append(a)

    # the connections from parameter connectors: applied after every direct value, so they win
    passed_over = set()
    for (comp, var), feeders in fed.items():
        valued = [(connectors[n][0] if n in connectors else 0, i, n, lt) for i, (n, lt) in enumerate(feeders)
                  if n in connector_values]
        if not valued:
            continue  # no value to pass on: the parameter keeps its own
        _, _, name, lt = min(valued)  # the outermost: data flows from a system's connector inwards
        value, src = connector_values[name]
        if lt is not None and isinstance(value, float):
            value = lt.factor * value + lt.offset
        link = f"{name} -> {comp}.{var}"
        what = f"{name} = {src.value!r} from {src.origin}"
        unit = src.unit or (connectors[name][1].unit if name in connectors else None)
        rv = component_value(ParameterAssignment(comp, var, src.type, value, unit, f"connection {link} ({what})",
                                                 from_ssd=src.from_ssd, unit_definition=src.unit_definition))
        if rv is None:
            continue
        rv.connection = link
        out[(comp, var)] = rv
        for d in direct.get((comp, var), []):
            given = f"{name} = {src.value!r}" + (" from the same source" if d.origin == src.origin else
                                                  f" from {src.origin}")
            warnings.append(f"{d.origin}: the value {d.value!r} for {comp}.{var} has no effect: the connection "
                            f"{link} sets it to {rv.value!r} ({given}).")
        for _, _, other, _ in valued:
            if other != name and other not in passed_over:
                passed_over.add(other)
                o = connector_values[other][1]
                warnings.append(f"{o.origin}: the value {o.value!r} for {other} has no effect: {other} is fed "
                                f"from {name} through the connections ({what}).")
    for w in warnings:
        _log.warning("%s", w)
    for n in notes:
        _log.info("%s", n)
    return out, notes + warnings


def parse_set_options(items: Sequence[str]) -> Dict[str, str]:
    """Parse command-line overrides ``["component.variable=value", ...]`` into ``start_values``.

    Values stay strings; the master converts them with the variable's type from the
    model description. The last occurrence of a name wins.

    Raises
    ------
    ValueError
        If an item has no ``=`` or an empty name.

    Examples
    --------
    >>> parse_set_options(["controller.omega_o=300", "plant.solver.mode=nonlinear"])
    {'controller.omega_o': '300', 'plant.solver.mode': 'nonlinear'}
    """
    out: Dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--set expects component.variable=value, got {item!r}")
        out[name.strip()] = value.strip()
    return out
