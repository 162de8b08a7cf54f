"""FMI 3.0 co-simulation FMUs in the master, as if they were FMI 2.0 ones.

The master (:mod:`cosim.master.simulation`) knows FMI 2.0: scalar variables with value
references, and raw ``fmi2SetReal(component, vr, n, values)`` /
``fmi2DoStep(component, t, h, noSetPrior)`` calls in its stepping loops. An FMI 3.0
co-simulation FMU is brought to it by two pieces:

- :func:`flat_model_description` turns the FMU's FMI 3.0 model description (read by
  ``fmpy.read_model_description``) into an FMI 2.0-looking one: every array
  variable becomes one scalar per element, named as the project's FMI 2.0 FMUs name
  vector elements, 1-based and row-major (``leg.force`` of dimension 6 becomes
  ``leg.force[1]`` .. ``leg.force[6]``, a 3 x 3 ``payload.inertia`` becomes
  ``payload.inertia[1,1]`` .. ``payload.inertia[3,3]``); the value references are
  flat element indices 0 .. n-1. Types map
  Float64/Float32 to Real, every integer type (Int8 .. Int64, UInt8 .. UInt64) and
  Enumeration to Integer, Boolean and String to themselves; causality, variability,
  initial, start values (per element), units (the FMU's ``UnitDefinitions`` and
  declared types) are kept. Binary variables are left out of the view (the master has
  no Binary type) and listed in its ``not_carried``, so that a connection, a parameter
  binding or a start value naming one is refused with that reason, not as unknown.
- :class:`FMI3Instance` is an :class:`cosim.fmi.fmi2.FMUInstance` whose
  ``functions`` dict holds callables with the signatures of FMI 2.0's raw ctypes
  functions (``fmi2SetReal``, ``fmi2GetReal``, ``fmi2DoStep``, Integer, Boolean,
  String and the lifecycle calls). They map the flat element indices to (value
  reference, element) of the FMI 3.0 variables and call fmpy's raw FMI 3.0
  functions (:class:`fmpy.fmi3.FMU3Slave`): the master's loops run unchanged.
  ``native_pointers = False`` tells a compiled stepping kernel that these are
  Python callables, not C function pointers (it must use the Python loop).

The master's Integer is FMI 2.0's fmi2Integer, 32 bits signed; the adapter converts
exactly between it and each FMI 3.0 integer type, with the FMI 3.0 function of that type
(``fmi3GetUInt64`` with ``uint64_t`` values, ...) and range checks both ways: a value
set that the variable's type cannot hold (-1 for a UInt32) is refused before the FMU
is called, and a value got that an int32 cannot hold (a UInt32 of 3000000000, an Int64
of 2**40) is refused where it is read; either is fmi2Error, with a log line naming the
component, the variable, the value and the range, and the master's
:class:`~cosim.errors.FMICallError` names the FMI 3.0 function (``fmi3GetUInt32``) and
the simulated time. A start value in the model description outside int32 (or outside
its own type) is refused at set-up. Float32 values are rounded to the nearest float32
when set and exact when got.

FMI 3.0 sets an array whole, so the adapter keeps a shadow copy of what was set (every
input and parameter element, from the start values on): setting one element sets its
array with the others unchanged. The instance's ``lifecycle`` and the errors of its
own calls name the FMI 3.0 functions; the master's stepping loops name the FMI 2.0
call they made (``fmi2DoStep``), and the FMU's log line the FMI 3.0 one.

Not supported, refused at set-up with a message naming the component and the
variable: clocks and clocked variables, String arrays, and structural parameters other
than array dimensions (those, fixed or tunable, keep their start value, since
configuration mode is never entered, and are not exposed).
FMUs that need event mode are run without it (``eventModeUsed = false``); an FMU that
asks to terminate in ``fmi3DoStep`` ends the run with fmi2Discard and a log line.

An FMI 3.0 model-exchange FMU gets the same view (its ``derivatives`` one flat element
per continuous state) and runs as :class:`cosim.fmi.fmi3_me.FMI3ModelExchangeInstance`.
"""
from __future__ import annotations

import ctypes
import itertools
import math
import pathlib
from ctypes import POINTER, byref, c_bool, c_char_p, c_double, c_int, c_uint
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
from attrs import define, evolve, field

from fmpy.model_description import ModelDescription, ModelVariable, Unknown

from cosim.errors import CosimError, FMICallError
from cosim.fmi.fmi2 import _VALUE_FUNCTIONS, INSTANTIATED, STEP_FAILED, STEPPING, TERMINATED, FMUInstance

__all__ = ["FlatModelDescription", "FMI3Instance", "flat_model_description", "UnsupportedFMI3Error"]



class UnsupportedFMI3Error(CosimError):
    """An FMI 3.0 FMU uses a feature the master cannot run (names component and variable)."""


# FMI 3.0 type -> (FMI 2.0 type the master sees, numpy dtype of the FMI 3.0 C type, FMI 3.0 function suffix)
_TYPES = {
    "Float64": ("Real", np.float64, "Float64"),
    "Float32": ("Real", np.float32, "Float32"),
    "Int64": ("Integer", np.int64, "Int64"),
    "Int32": ("Integer", np.int32, "Int32"),
    "Int16": ("Integer", np.int16, "Int16"),
    "Int8": ("Integer", np.int8, "Int8"),
    "UInt64": ("Integer", np.uint64, "UInt64"),
    "UInt32": ("Integer", np.uint32, "UInt32"),
    "UInt16": ("Integer", np.uint16, "UInt16"),
    "UInt8": ("Integer", np.uint8, "UInt8"),
    "Enumeration": ("Integer", np.int64, "Int64"),
    "Boolean": ("Boolean", np.bool_, "Boolean"),
    "String": ("String", None, "String"),
}
#: what the master's FMI 2.0 calls carry: fmi2Real is double, fmi2Integer and fmi2Boolean are int
_FMI2_DTYPE = {"Real": np.float64, "Integer": np.int32, "Boolean": np.int32}
_FMI2_CTYPE = {"Real": c_double, "Integer": c_int, "Boolean": c_int}
#: the range of the master's Integer: fmi2Integer, a 32-bit signed C int
INT32_RANGE = (-2 ** 31, 2 ** 31 - 1)
#: FMI 3.0 integer type -> the range of its C type (Enumeration is accessed as Int64)
_RANGES = {t: (int(np.iinfo(dt).min), int(np.iinfo(dt).max)) for t, (t2, dt, _) in _TYPES.items() if t2 == "Integer"}
#: the FMI 3.0 integer types whose values the master's Integer may not hold, and those that may not hold its values
_WIDER = frozenset(t for t, (lo, hi) in _RANGES.items() if lo < INT32_RANGE[0] or hi > INT32_RANGE[1])
_NARROWER = frozenset(t for t, (lo, hi) in _RANGES.items() if lo > INT32_RANGE[0] or hi < INT32_RANGE[1])
_INT32_WHY = f"it is 32-bit signed, as FMI 2.0's fmi2Integer ({INT32_RANGE[0]} .. {INT32_RANGE[1]})"
#: the FMI 3.0 function behind each FMI 2.0 call the master makes (for the lifecycle record and errors); a
#: value call names the function of the variable's own type where it failed (FMI3Instance.fmi_name)
_FMI3_NAMES = {
    "fmi2EnterInitializationMode": "fmi3EnterInitializationMode",
    "fmi2ExitInitializationMode": "fmi3ExitInitializationMode",
    "fmi2Terminate": "fmi3Terminate", "fmi2Reset": "fmi3Reset", "fmi2DoStep": "fmi3DoStep",
    "fmi2FreeInstance": "fmi3FreeInstance",
    **{f"fmi2{op}{t2}": f"fmi3{op}{t3}" for op in ("Get", "Set")
       for t2, t3 in (("Real", "Float64"), ("Integer", "Int32"), ("Boolean", "Boolean"), ("String", "String"))},
}
_REFUSED = {
    "Clock": "clocks are not supported",
}
#: why a Binary variable is left out of the flat view (and anything naming it is refused)
BINARY_NOT_CARRIED = ("is a Binary variable, and Binary variables are not carried by this master (FMI 2.0, as "
                      "the master sees components, has no Binary type): it is left out of the component's "
                      "variables and cannot be connected, bound or given a value")


@define(eq=False)
class _Var3:
    """One FMI 3.0 variable as the adapter maps it."""

    variable: Any  #: fmpy's ModelVariable (FMI 3.0)
    fmi3_type: str
    fmi2_type: str
    shape: Tuple[int, ...]
    count: int
    flat_start: int  #: flat index of its first element
    offset: int = 0  #: position of its first element in the shadow buffer of its FMI 3.0 type


@define(eq=False)
class FlatModelDescription(ModelDescription):
    """An FMI 3.0 model description seen as FMI 2.0 (scalar variables ``name[i]``).

    ``fmi3`` is the original description, ``fmi3_variables`` the FMI 3.0 variables
    in flat order and ``flat`` the (variable index, element) of each flat index.
    """

    fmi3: Any = None
    fmi3_variables: List[_Var3] = field(factory=list)
    flat: List[Tuple[int, int]] = field(factory=list)
    #: variables of the FMU left out of the view, ``{name: why}`` (Binary ones), for the master's messages
    not_carried: Dict[str, str] = field(factory=dict)

    def why_not_carried(self, name: str) -> Optional[str]:
        """Why ``name`` (a variable, or ``name[i]`` of an array) is not in the view, or None if it is not left out."""
        why = self.not_carried.get(name)
        if why is None and name.endswith("]") and "[" in name:
            why = self.not_carried.get(name[:name.index("[")])
        return why


def _element_names(name: str, shape: Tuple[int, ...]) -> List[str]:
    if not shape:
        return [name]
    return [f"{name}[{','.join(str(i + 1) for i in idx)}]" for idx in itertools.product(*[range(n) for n in shape])]


def _start_tokens(v, count: int) -> List[Optional[str]]:
    if v.start is None:
        return [None] * count
    if count == 1 and not v.shape:
        return [v.start]
    tokens = str(v.start).split()
    if len(tokens) == 1:
        return tokens * count
    if len(tokens) != count:
        raise CosimError(f"variable {v.name!r}: {len(tokens)} start values for an array of {count} elements")
    return tokens


def flat_model_description(component: str, md) -> FlatModelDescription:
    """The FMI 2.0 view of an FMI 3.0 co-simulation model description (see the module docstring).

    Binary variables (and their aliases) are left out of the view and listed in its
    ``not_carried``.

    Raises
    ------
    UnsupportedFMI3Error
        Naming the component and the variable, for a feature the adapter cannot run.
    """
    if md.coSimulation is None and md.modelExchange is None:
        raise UnsupportedFMI3Error(f"component {component!r}: the FMI {md.fmiVersion} FMU {md.modelName!r} has "
                                   "neither a co-simulation nor a model-exchange interface (scheduled execution is "
                                   "not supported); this master runs FMI 3.0 co-simulation and model-exchange FMUs")
    dimension_vrs = {d.valueReference for v in md.modelVariables for d in v.dimensions if d.valueReference is not None}
    variables: List[ModelVariable] = []
    var3s: List[_Var3] = []
    flat: List[Tuple[int, int]] = []
    by_vr: Dict[int, int] = {}
    offsets: Dict[str, int] = {}
    aliases = []
    not_carried: Dict[str, str] = {}
    for v in md.modelVariables:
        if v.causality == "independent":
            continue
        if v.alias is not None:
            aliases.append(v)
            continue
        where = f"component {component!r}: variable {v.name!r} (value reference {v.valueReference}, {v.type})"
        if v.type == "Binary":
            not_carried[v.name] = BINARY_NOT_CARRIED
            continue
        if v.causality == "structuralParameter":
            if v.valueReference in dimension_vrs:
                # the dimension of an array, fixed at its start value: configuration mode is never entered,
                # so a tunable one (the Reference FMU StateSpace's m, n, r) keeps its start too; not exposed
                continue
            raise UnsupportedFMI3Error(
                f"{where}: structural parameters are supported only as array dimensions (configuration "
                "mode is not used); this one is not the dimension of an array")
        if v.type in _REFUSED:
            raise UnsupportedFMI3Error(f"{where}: {_REFUSED[v.type]} by this master; use an FMU without it or "
                                       "leave the component out")
        if v.clocks:
            raise UnsupportedFMI3Error(f"{where}: clocked variables (clocks=...) are not supported by this master")
        if v.type not in _TYPES:
            raise UnsupportedFMI3Error(f"{where}: type {v.type} is not supported by this master")
        fmi2_type, dtype, _ = _TYPES[v.type]
        shape = tuple(int(n) for n in (v.shape or ()))
        if v.dimensions and fmi2_type == "String":
            raise UnsupportedFMI3Error(f"{where}: String arrays are not supported by this master")
        count = int(np.prod(shape)) if shape else 1
        if count == 0:
            raise UnsupportedFMI3Error(f"{where}: an array of size 0 cannot be connected")
        try:
            starts = _start_tokens(v, count)
        except CosimError as e:
            raise CosimError(f"component {component!r}: {e}") from None
        if fmi2_type == "Integer":
            _check_integer_starts(where, v.type, starts)
        var3 = _Var3(v, v.type, fmi2_type, shape, count, len(flat))
        if dtype is not None:
            var3.offset = offsets.get(v.type, 0)
            offsets[v.type] = var3.offset + count
        by_vr[v.valueReference] = len(var3s)
        for e, (name, start) in enumerate(zip(_element_names(v.name, shape), starts)):
            if fmi2_type == "Boolean" and start is not None:
                start = "true" if start.lower() in ("true", "1") else "false"
            description = v.description
            if shape:
                description = f"{description or v.name}, element {name[len(v.name) + 1:-1]} of the FMI 3.0 array"
            variables.append(ModelVariable(
                name=name, valueReference=len(flat), type=fmi2_type, description=description,
                causality=v.causality, variability=v.variability, initial=v.initial, declaredType=v.declaredType,
                quantity=v.quantity, unit=v.unit, displayUnit=v.displayUnit, relativeQuantity=v.relativeQuantity,
                min=v.min, max=v.max, nominal=v.nominal, unbounded=v.unbounded, start=start,
                sourceline=v.sourceline))
            flat.append((len(var3s), e))
        var3s.append(var3)
    for a in aliases:  # FMI 2.0 aliases: the same value references under another name
        i = by_vr.get(a.alias.valueReference)
        if i is None:
            if a.alias.name in not_carried:
                not_carried[a.name] = not_carried[a.alias.name]
            continue
        base = var3s[i]
        for e, name in enumerate(_element_names(a.name, base.shape)):
            src = variables[base.flat_start + e]
            variables.append(evolve(src, name=name, description=a.description or src.description))
    derivatives = []  # model exchange: one per state element, in the FMU's order
    for u in md.derivatives:
        i = by_vr.get(u.variable.valueReference)
        if i is None:
            raise UnsupportedFMI3Error(f"component {component!r}: the continuous state derivative "
                                       f"{u.variable.name!r} is not a variable the master maps")
        base = var3s[i]
        derivatives += [Unknown(variable=variables[base.flat_start + e]) for e in range(base.count)]
    def unknowns(listed):  # ModelStructure unknowns, element by element, with their dependencies (algebraic loops)
        out = []
        for u in listed:
            i = by_vr.get(u.variable.valueReference)
            if i is None:
                continue
            deps = None
            if u.dependencies is not None:
                deps = []
                for d in u.dependencies:
                    j = by_vr.get(d.valueReference)
                    if j is not None:
                        deps += [variables[var3s[j].flat_start + e] for e in range(var3s[j].count)]
            base = var3s[i]
            out += [Unknown(variable=variables[base.flat_start + e], dependencies=None if deps is None else list(deps))
                    for e in range(base.count)]
        return out

    flat_md = FlatModelDescription(
        fmiVersion="2.0", modelName=md.modelName, instantiationToken=md.instantiationToken,
        description=md.description, author=md.author, version=md.version, generationTool=md.generationTool,
        generationDateAndTime=md.generationDateAndTime, variableNamingConvention="structured",
        logCategories=md.logCategories, defaultExperiment=md.defaultExperiment, coSimulation=md.coSimulation,
        modelExchange=md.modelExchange, derivatives=derivatives, outputs=unknowns(md.outputs),
        initialUnknowns=unknowns(md.initialUnknowns),
        numberOfEventIndicators=int(md.numberOfEventIndicators or 0),
        unitDefinitions=md.unitDefinitions, typeDefinitions=md.typeDefinitions, modelVariables=variables,
        fmi3=md, fmi3_variables=var3s, flat=flat, not_carried=not_carried)
    return flat_md


def _check_integer_starts(where: str, fmi3_type: str, starts: List[Optional[str]]) -> None:
    """Refuse a start value its FMI 3.0 type cannot hold, or one the master's Integer (int32) cannot."""
    lo, hi = _RANGES[fmi3_type]
    for e, token in enumerate(starts):
        if token is None:
            continue
        try:
            value = int(token)
        except ValueError:
            raise UnsupportedFMI3Error(f"{where}: start value {token!r} is not an integer") from None
        element = f" (element {e + 1})" if len(starts) > 1 else ""
        if not lo <= value <= hi:
            raise UnsupportedFMI3Error(f"{where}: start value {value}{element} is outside the range of "
                                       f"{fmi3_type} ({lo} .. {hi})")
        if not INT32_RANGE[0] <= value <= INT32_RANGE[1]:
            raise UnsupportedFMI3Error(f"{where}: start value {value}{element} does not fit the master's Integer: "
                                       f"{_INT32_WHY}; use an FMU whose start value fits")


# --------------------------------------------------------------------------- the instance
def _address(p) -> int:
    return ctypes.cast(p, ctypes.c_void_p).value or 0


class _Plan:
    """How one (value references, type) request of the master maps to FMI 3.0 calls."""

    __slots__ = ("groups", "direct", "view", "refs")

    def __init__(self):
        #: per FMI 3.0 type: (function, vr3 array, nvr, buffer, its pointer, n values, FMI 3.0 type,
        #: shadow index of each buffer element, request positions, their buffer positions, the function's name,
        #: the range to check the values against or None)
        self.groups = []
        #: (function, vr3 array, nvr, n values, the function's name) when the caller's buffer can go straight through
        self.direct = None
        self.view = None  # the caller's buffer as a numpy array
        self.refs = ()  # the flat value references of the request


class FMI3Instance(FMUInstance):
    """An FMI 3.0 co-simulation FMU presented as :class:`cosim.fmi.fmi2.FMUInstance`.

    ``model_description`` is the :class:`FlatModelDescription`; ``functions`` holds
    FMI 2.0-signature callables (see the module docstring). The FMI 3.0 state
    machine follows from the FMI 2.0 calls the master makes: ``fmi2SetupExperiment``
    records the start and stop time, ``fmi2EnterInitializationMode`` calls
    ``fmi3EnterInitializationMode`` with them.
    """

    #: the entries of ``functions`` are Python callables, not the FMU's C functions
    native_pointers = False
    fmi_version = "3.0"

    def __init__(self, name: str, model_description: FlatModelDescription, unzipdir: str, log_capacity: int = 500):
        super().__init__(name, model_description, unzipdir, log_capacity)
        self._var3 = model_description.fmi3_variables
        self._flat = model_description.flat
        self._plans: Dict[Tuple, _Plan] = {}
        self._experiment = (0, 0.0, 0.0, 0, 0.0)
        self._shadow: Dict[str, np.ndarray] = {}
        self._strings: Dict[int, bytes] = {}
        self._step_flags = (c_bool(), c_bool(), c_bool(), c_double())
        self._step_refs = tuple(byref(x) for x in self._step_flags)
        #: the FMI 3.0 function of the last failed value call, per FMI 2.0 entry (fmi2GetInteger: fmi3GetUInt64)
        self._failed_as: Dict[str, str] = {}
        self._reset_shadow()

    def __repr__(self) -> str:
        return f"FMI3Instance({self.name!r}, state={self.state!r})"

    # ------------------------------------------------------------------ shadow of set values
    def _reset_shadow(self) -> None:
        sizes: Dict[str, int] = {}
        for v in self._var3:
            if _TYPES[v.fmi3_type][1] is not None:
                sizes[v.fmi3_type] = max(sizes.get(v.fmi3_type, 0), v.offset + v.count)
        self._shadow = {t: np.zeros(n, dtype=_TYPES[t][1]) for t, n in sizes.items()}
        flat_vars = self.model_description.modelVariables
        for v in self._var3:
            if _TYPES[v.fmi3_type][1] is None:
                continue
            buf = self._shadow[v.fmi3_type]
            for e in range(v.count):
                s = flat_vars[v.flat_start + e].start
                if s is None:
                    continue
                if v.fmi2_type == "Boolean":
                    buf[v.offset + e] = s == "true"
                else:
                    buf[v.offset + e] = float(s) if v.fmi2_type == "Real" else int(s)

    # ------------------------------------------------------------------ logging
    def _log_message(self, env, status, category, message) -> None:
        self._on_log(None, status, category, message)

    def _refuse_request(self, function: str, text: str) -> int:
        self._on_log(None, 3, b"cosim", f"{function} (FMI 3.0 adapter): {text}".encode())
        return 3

    # ------------------------------------------------------------------ lifecycle
    def instantiate(self) -> None:
        """Load the library and call ``fmi3InstantiateCoSimulation`` (logging on, no event mode)."""
        from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

        md = self.model_description
        try:
            self._fmu = FMU3Slave(guid=md.guid, unzipDirectory=self.unzipdir,
                                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        except Exception as e:
            raise CosimError(f"component {self.name!r}: cannot load the FMI 3.0 FMU's shared library: {e}") from e
        self.fmi3 = self._fmu._functions
        self._log_callback = fmi3LogMessageCallback(self._log_message)
        self._intermediate = fmi3IntermediateUpdateCallback()
        resources = str(pathlib.Path(self.unzipdir, "resources")) + "/"
        handle = self.fmi3["fmi3InstantiateCoSimulation"](
            self.name.encode("utf-8"), md.guid.encode("utf-8"), resources.encode("utf-8"), False, True,
            False, False, None, 0, None, self._log_callback, self._intermediate)
        if not handle:
            self._fmu.freeLibrary()
            self._fmu = None
            raise FMICallError(self.name, "fmi3InstantiateCoSimulation", 3, None, self.log_lines())
        self.component = ctypes.c_void_p(handle)
        self._fmu.component = handle
        self.functions = self._fmi2_functions()
        self.lifecycle.append("fmi3InstantiateCoSimulation")
        self.state = INSTANTIATED

    #: the FMI 3.0 function behind each FMI 2.0-shaped entry of ``functions`` (for messages); a value call
    #: that failed is named by the function of the type it failed on (:meth:`fmi_name`)
    FMI3_NAMES = {**_FMI3_NAMES, "fmi2SetupExperiment": "fmi3EnterInitializationMode"}

    def fmi_name(self, function: str) -> str:
        """The FMI 3.0 function behind an entry of ``functions``: for a value call that failed, the one of the
        variable's type that failed or was refused (``fmi2GetInteger``: ``fmi3GetUInt32``)."""
        return self._failed_as.get(function) or self.FMI3_NAMES.get(function, function)

    def asks_to_terminate(self) -> bool:
        """``terminateSimulation`` of the last ``fmi3DoStep`` (which the adapter reported as a discard)."""
        return bool(self._step_flags[1].value)

    def last_successful_time(self) -> Optional[float]:
        """``lastSuccessfulTime`` of the last ``fmi3DoStep``, when it asked to end the simulation
        (``currentCommunicationPoint + communicationStepSize`` for a step the FMU completed)."""
        if not self._step_flags[1].value:
            return None
        t = self._step_flags[3].value
        return t if math.isfinite(t) else None

    def _fmi2_functions(self) -> Dict[str, Any]:
        f3, inst = self.fmi3, self.component
        flags, refs = self._step_flags, self._step_refs

        def setup_experiment(_c, tol_defined, tol, start, stop_defined, stop):
            self._experiment = (tol_defined, tol, start, stop_defined, stop)
            return 0

        def enter_initialization_mode(_c):
            return f3["fmi3EnterInitializationMode"](inst, *self._experiment)

        def do_step(_c, t, h, no_set_prior):
            s = f3["fmi3DoStep"](inst, t, h, bool(no_set_prior), *refs)
            if s <= 1 and flags[1].value:
                self._on_log(None, 2, b"cosim", f"fmi3DoStep from t = {t!r} s: the FMU asked to terminate the "
                                                "simulation (terminateSimulation = true)".encode())
                return 2
            return s

        def reset(_c):
            s = f3["fmi3Reset"](inst)
            if s <= 1:
                self._reset_shadow()
                self._strings.clear()
            return s

        def free_instance(_c):
            f3["fmi3FreeInstance"](inst)

        functions = {
            "fmi2SetupExperiment": setup_experiment,
            "fmi2EnterInitializationMode": enter_initialization_mode,
            "fmi2ExitInitializationMode": lambda _c: f3["fmi3ExitInitializationMode"](inst),
            "fmi2Terminate": lambda _c: f3["fmi3Terminate"](inst),
            "fmi2Reset": reset,
            "fmi2FreeInstance": free_instance,
            "fmi2DoStep": do_step,
        }
        for t in ("Real", "Integer", "Boolean"):
            functions[f"fmi2Get{t}"] = self._getter(t)
            functions[f"fmi2Set{t}"] = self._setter(t)
        functions["fmi2GetString"] = self._string_access("Get")
        functions["fmi2SetString"] = self._string_access("Set")
        return functions

    # ------------------------------------------------------------------ value access
    def _plan(self, op: str, t: str, vr, n: int, values) -> Any:
        """The plan for a request, built once per (value references, buffer); an int status on a bad request."""
        refs = tuple(vr[:n])
        key = (op, t, refs, _address(values))
        plan = self._plans.get(key)
        if plan is not None:
            return plan
        if len(self._plans) > 256:  # one-off requests (set_value, get_value) with buffers of their own
            self._plans.clear()
        fn = f"fmi2{op}{t}"
        touched: Dict[int, None] = {}
        for r in refs:
            if r >= len(self._flat):
                return self._refuse_request(fn, f"unknown value reference {r} (this FMU has 0 .. "
                                                f"{len(self._flat) - 1})")
            i, _ = self._flat[r]
            if self._var3[i].fmi2_type != t:
                v = self.model_description.modelVariables[r]
                return self._refuse_request(fn, f"value reference {r} is {v.name}, a {v.type}, not a {t}")
            touched[i] = None
        plan = _Plan()
        plan.refs = refs
        plan.view = np.ctypeslib.as_array((_FMI2_CTYPE[t] * max(n, 1)).from_address(_address(values)))[:n] \
            if n else np.zeros(0, dtype=_FMI2_DTYPE[t])
        by_type: Dict[str, List[int]] = {}
        for i in touched:
            by_type.setdefault(self._var3[i].fmi3_type, []).append(i)
        whole = [self._var3[i] for i in touched]
        expected = [v.flat_start + e for v in whole for e in range(v.count)]
        if (len(by_type) == 1 and list(refs) == expected
                and np.dtype(_TYPES[whole[0].fmi3_type][1]) == np.dtype(_FMI2_DTYPE[t])):
            vr3 = (c_uint * len(whole))(*[v.variable.valueReference for v in whole])
            name3 = f"fmi3{op}{_TYPES[whole[0].fmi3_type][2]}"
            plan.direct = (self.fmi3[name3], vr3, len(whole), n, name3)
        for t3, idx in by_type.items():
            vs = [self._var3[i] for i in idx]
            if op == "Set":  # whole arrays, in the order of the shadow buffer
                vs.sort(key=lambda v: v.offset)
            vr3 = (c_uint * len(vs))(*[v.variable.valueReference for v in vs])
            shadow_idx = np.array([v.offset + e for v in vs for e in range(v.count)], dtype=np.intp)
            buf = np.zeros(len(shadow_idx), dtype=_TYPES[t3][1])
            pos = {}
            for k, (v, e) in enumerate((v, e) for v in vs for e in range(v.count)):
                pos[v.flat_start + e] = k
            req_k = [k for k, r in enumerate(refs) if self._var3[self._flat[r][0]].fmi3_type == t3]
            in_buf = np.array([pos[refs[k]] for k in req_k], dtype=np.intp)
            ptr = buf.ctypes.data_as(POINTER(np.ctypeslib.as_ctypes_type(buf.dtype)))
            name3 = f"fmi3{op}{_TYPES[t3][2]}"
            # what the master's Integer cannot hold (a get) and what the FMU's type cannot (a set)
            bounds = None
            if t == "Integer" and t3 in (_WIDER if op == "Get" else _NARROWER):
                bounds = INT32_RANGE if op == "Get" else _RANGES[t3]
            plan.groups.append((self.fmi3[name3], vr3, len(vs), buf, ptr, len(buf), t3,
                                shadow_idx, np.array(req_k, dtype=np.intp), in_buf, name3, bounds))
        self._plans[key] = plan
        return plan

    def _lookup(self, fast: Dict, op: str, t: str, vr, n: int, values) -> Any:
        """The plan for a call, by the identity of its arrays (which the master allocates once and which the
        entry keeps alive, so that no other object can take their identity), else by their content."""
        entry = fast.get((id(vr), n, id(values)))
        if entry is not None:
            return entry[0]
        plan = self._plan(op, t, vr, n, values)
        if not isinstance(plan, int):
            if len(fast) > 256:  # one-off requests (set_value, get_value) with arrays of their own
                fast.clear()
            fast[(id(vr), n, id(values))] = (plan, vr, values)
        return plan

    def _out_of_range(self, name3: str, plan: _Plan, req_k, x, bounds, t3: str, op: str) -> int:
        """Refuse a value that does not fit (fmi2Error with a log line naming the variable and the value)."""
        j = next(j for j, value in enumerate(x.tolist()) if not bounds[0] <= value <= bounds[1])
        value = x.tolist()[j]
        name = self.model_description.modelVariables[plan.refs[int(req_k[j])]].name
        if op == "Get":
            text = (f"component {self.name!r}: variable {name!r} ({t3}) has the value {value}, which the master's "
                    f"Integer cannot hold: {_INT32_WHY}; keep it in that range through the FMU's inputs and "
                    "parameters")
        else:
            text = (f"component {self.name!r}: variable {name!r} ({t3}) cannot hold the value {value}: {t3} holds "
                    f"{bounds[0]} .. {bounds[1]}; nothing was set (the FMU was not called)")
        return self._refuse_request(name3, text)

    def _getter(self, t: str):
        inst = self.component
        fast: Dict = {}
        fn = f"fmi2Get{t}"

        def get(_c, vr, n, values):
            plan = self._lookup(fast, "Get", t, vr, n, values)
            if isinstance(plan, int):
                self._failed_as.pop(fn, None)
                return plan
            if plan.direct is not None:
                f, vr3, nvr, nv, name3 = plan.direct
                s = f(inst, vr3, nvr, values, nv)
                if s > 1:
                    self._failed_as[fn] = name3
                return s
            worst = 0
            for f, vr3, nvr, buf, ptr, nv, t3, _sidx, req_k, in_buf, name3, bounds in plan.groups:
                s = f(inst, vr3, nvr, ptr, nv)
                if s > 1:
                    self._failed_as[fn] = name3
                    return s
                worst = max(worst, s)
                x = buf[in_buf]
                if bounds is not None and (x.min() < bounds[0] or x.max() > bounds[1]):
                    self._failed_as[fn] = name3
                    return self._out_of_range(name3, plan, req_k, x, bounds, t3, "Get")
                plan.view[req_k] = x
            return worst

        return get

    def _setter(self, t: str):
        inst = self.component
        fast: Dict = {}
        fn = f"fmi2Set{t}"

        def set_(_c, vr, n, values):
            plan = self._lookup(fast, "Set", t, vr, n, values)
            if isinstance(plan, int):
                self._failed_as.pop(fn, None)
                return plan
            if plan.direct is not None:  # whole arrays in order: the caller's buffer goes to the FMU as it is
                f, vr3, nvr, nv, name3 = plan.direct
                s = f(inst, vr3, nvr, values, nv)
                if s <= 1:
                    _f, _v, _n, _b, _p, _nv, t3, sidx, req_k, in_buf, _name3, _bounds = plan.groups[0]
                    self._shadow[t3][sidx[in_buf]] = plan.view[req_k]
                else:
                    self._failed_as[fn] = name3
                return s
            worst = 0
            for f, vr3, nvr, buf, ptr, nv, t3, sidx, req_k, in_buf, name3, bounds in plan.groups:
                x = plan.view[req_k]
                if bounds is not None and (x.min() < bounds[0] or x.max() > bounds[1]):
                    self._failed_as[fn] = name3  # refused before the FMU is called, its shadow unchanged
                    return self._out_of_range(name3, plan, req_k, x, bounds, t3, "Set")
                shadow = self._shadow[t3]
                before = shadow[sidx]
                shadow[sidx[in_buf]] = (x != 0) if t == "Boolean" else x
                np.take(shadow, sidx, out=buf)
                s = f(inst, vr3, nvr, ptr, nv)
                if s > 1:
                    shadow[sidx] = before
                    self._failed_as[fn] = name3
                    return s
                worst = max(worst, s)
            return worst

        return set_

    def _string_access(self, op: str):
        inst = self.component
        fn = f"fmi2{op}String"

        def access(_c, vr, n, values):
            refs = list(vr[:n])
            for r in refs:
                if r >= len(self._flat) or self._var3[self._flat[r][0]].fmi2_type != "String":
                    return self._refuse_request(fn, f"value reference {r} is not a String of this FMU")
            vr3 = (c_uint * n)(*[self._var3[self._flat[r][0]].variable.valueReference for r in refs])
            return self.fmi3[f"fmi3{op}String"](inst, vr3, n, ctypes.cast(values, POINTER(c_char_p)), n)

        return access

    # ------------------------------------------------------------------ calls, under their FMI 3.0 names
    def call(self, function: str, *args, time: Optional[float] = None, step_index: Optional[int] = None) -> int:
        """As :meth:`FMUInstance.call`; the lifecycle and errors name the FMI 3.0 function that was called."""
        status = self.functions[function](self.component, *args)
        name = self.fmi_name(function) if status > 1 else _FMI3_NAMES.get(function, function)
        if function not in _VALUE_FUNCTIONS and function != "fmi2SetupExperiment":  # that one calls nothing
            self.lifecycle.append(name)
        if status > 1:
            self.fail(name, status, time, step_index)
        return status

    def terminate(self, time: Optional[float] = None) -> None:
        """``fmi3Terminate`` if the FMI state allows it (step mode, also after a discarded step)."""
        if self.state in (STEPPING, STEP_FAILED):
            status = self.functions["fmi2Terminate"](self.component)
            self.lifecycle.append("fmi3Terminate")
            if status > 1:
                self.mark_failed(status)
                self._logger.error("fmi3Terminate of %s returned status %s", self.name, status)
            else:
                self.state = TERMINATED

    # ------------------------------------------------------------------ end
    def free(self) -> None:
        """``fmi3FreeInstance`` and unload the library (safe to call twice)."""
        if self._fmu is None or self.state == "freed":
            return
        try:
            if self.component:
                self.fmi3["fmi3FreeInstance"](self.component)
                self.lifecycle.append("fmi3FreeInstance")
        finally:
            self.state = "freed"
            self.component = None
            self._plans.clear()
            try:
                self._fmu.freeLibrary()
            except Exception as e:  # pragma: no cover
                self._logger.warning("freeing the library of %s failed: %s", self.name, e)
            self._fmu = None
