"""A thin base for pythonfmu slaves: array-backed variables, units, honest ModelStructure.

pythonfmu 0.7.0 falls short of a clean model description (no ``unit``/``min``/
``max`` on ``Real``, no ``InitialUnknowns``, no output ``dependencies``) and calls one
Python getter per value on every ``fmi2GetReal``. :class:`ArraySlave` keeps every
Real variable in one float64 array indexed by value reference, so ``get_real`` and
``set_real`` are single numpy operations, and writes the complete model description
itself by extending :meth:`to_xml` (which the pythonfmu builder calls).

This module is bundled, byte-identical, into every FMU of the project (pythonfmu
puts each FMU's resources first on ``sys.path`` and Python caches modules by name
for the whole process, so shared module names must hold identical files).
"""
from __future__ import annotations

import contextlib
import ctypes
from typing import Dict, List, Optional, Sequence

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real, String
from xml.etree.ElementTree import Element, SubElement

__all__ = ["ArraySlave", "one_blas_thread", "UNIT_DEFINITIONS", "POSE_UNITS", "VEL_UNITS", "ACC_UNITS",
           "JERK_UNITS", "SNAP_UNITS", "WRENCH_UNITS"]

# units of the six components of a pose vector and of its derivatives (fmus/INTERFACE.md)
POSE_UNITS = ["m", "m", "m", "rad", "rad", "rad"]
VEL_UNITS = ["m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s"]
ACC_UNITS = ["m/s2", "m/s2", "m/s2", "rad/s2", "rad/s2", "rad/s2"]
JERK_UNITS = ["m/s3", "m/s3", "m/s3", "rad/s3", "rad/s3", "rad/s3"]
SNAP_UNITS = ["m/s4", "m/s4", "m/s4", "rad/s4", "rad/s4", "rad/s4"]
WRENCH_UNITS = ["N", "N", "N", "N.m", "N.m", "N.m"]

# FMI 2.0 BaseUnit exponents: kg, m, s, A, K, mol, cd, rad
UNIT_DEFINITIONS: Dict[str, Dict[str, int]] = {
    "1": {},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "m/s3": {"m": 1, "s": -3},
    "m/s4": {"m": 1, "s": -4},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "rad/s3": {"rad": 1, "s": -3},
    "rad/s4": {"rad": 1, "s": -4},
    "s": {"s": 1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "1/kg": {"kg": -1},
    "1/(kg.m)": {"kg": -1, "m": -1},
    "1/(kg.m2)": {"kg": -1, "m": -2},
    "Hz": {"s": -1},
}

def one_blas_thread():
    """A context in which the process's BLAS libraries use one thread (restored on exit).

    The set-up of a slave (the plant's linearization, its equilibrium solve, and the
    matrix exponential on the first step of each step size) is the only place where
    the slaves' numpy and scipy calls are large enough for OpenBLAS to hand work to its
    thread pool, and after such a call
    OpenBLAS's worker threads spin for about 0.1 s waiting for more: they burn a second
    CPU well into the stepping that follows (measured: CPU time 1.26x wall time over
    20000 steps of the default system). The step functions' own calls are too small to
    be threaded. The limit is scoped to the set-up, so nothing else of the host process
    (an importer's own numpy) changes. Without ``threadpoolctl`` this does nothing.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a runtime requirement
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


_CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "local": Fmi2Causality.local,
    "calculatedParameter": Fmi2Causality.calculatedParameter,
}
_VARIABILITY = {
    "fixed": Fmi2Variability.fixed,
    "tunable": Fmi2Variability.tunable,
    "continuous": Fmi2Variability.continuous,
    "discrete": Fmi2Variability.discrete,
    "constant": Fmi2Variability.constant,
}


class ArraySlave(Fmi2Slave):
    """pythonfmu slave whose Real variables live in one float64 array, ``self.values``.

    Each Real variable has a position in ``self.values``; declarations return
    positions (slices for vectors), which the subclass uses to read inputs and write
    outputs with numpy views. :meth:`reserve` adds positions that are not FMI
    variables (internal state), so that a subclass can lay out inputs, state and
    outputs to be operated on in place; everything in ``self.values`` is saved and
    restored with the FMU state.

    Subclasses declare variables with :meth:`real`, :meth:`real_vector`,
    :meth:`integer`, :meth:`boolean` and :meth:`string`, call :meth:`finalize` at the
    end of ``__init__``, and implement :meth:`initialize` (leave initialization mode),
    :meth:`step` (one communication step; return ``None`` on success or an error
    message) and, if their outputs depend on inputs in initialization mode,
    :meth:`update_initial_outputs`.
    """

    #: fixed communication step the FMU is made for; written to DefaultExperiment
    default_step_size: Optional[float] = None
    #: the DefaultExperiment's start and stop time [s] (every FMU states them)
    default_start_time: float = 0.0
    default_stop_time: float = 1.0

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._init_values: List[float] = []
        self.values = np.zeros(0)
        self._pos: List[int] = []  # value reference -> position in self.values (-1: not Real)
        self._pos_name: Dict[int, str] = {}
        self._is_real: List[bool] = []
        self._tunable: List[bool] = []
        self._meta: Dict[int, dict] = {}
        self._other: Dict[str, object] = {}
        self._names: Dict[str, int] = {}
        #: output name -> names it depends on in step mode (default: nothing)
        self.output_dependencies: Dict[str, List[str]] = {}
        #: output name -> names it depends on in initialization mode
        self.initial_dependencies: Dict[str, List[str]] = {}
        self.in_initialization = False
        self.initialized = False
        self.tuned = False

    # ------------------------------------------------------------------ declaration
    def _add(self, var, pos: int, meta: dict, tunable: bool) -> int:
        self.register_variable(var, nested=False)
        vr = var.value_reference
        self._names[var.name] = vr
        self._pos.append(pos)
        self._is_real.append(pos >= 0)
        self._tunable.append(tunable)
        self._meta[vr] = meta
        if pos >= 0:
            self._pos_name[pos] = var.name
        return vr

    def reserve(self, n: int, start: float = 0.0) -> slice:
        """Reserve ``n`` positions in ``self.values`` that are not FMI variables."""
        p = len(self._init_values)
        self._init_values.extend([float(start)] * n)
        return slice(p, p + n)

    def real(
        self,
        name: str,
        causality: str,
        start: float = 0.0,
        unit: str = "1",
        description: str = "",
        variability: Optional[str] = None,
        min: Optional[float] = None,
        max: Optional[float] = None,
    ) -> int:
        """Declare a Real variable; returns its position in ``self.values``."""
        if unit not in UNIT_DEFINITIONS:
            raise KeyError(f"unit {unit!r} of {name} is not in UNIT_DEFINITIONS")
        if variability is None:
            variability = "fixed" if causality == "parameter" else "continuous"
        pos = len(self._init_values)
        self._init_values.append(float(start))
        var = Real(
            name,
            causality=_CAUSALITY[causality],
            variability=_VARIABILITY[variability],
            description=f"{description} [{unit}]" if unit != "1" else description,
            getter=lambda pos=pos: float(self.values[pos]),
            setter=(lambda v, pos=pos: self.values.__setitem__(pos, v)) if causality in ("parameter", "input") else None,
        )
        self._add(var, pos, {"unit": unit, "min": min, "max": max}, variability == "tunable")
        return pos

    def real_vector(
        self,
        name: str,
        n: int,
        causality: str,
        start: Sequence[float] | float = 0.0,
        unit: Sequence[str] | str = "1",
        description: str = "",
        **kw,
    ) -> slice:
        """Declare ``name[1]..name[n]`` at consecutive positions; returns their slice."""
        starts = np.broadcast_to(np.asarray(start, dtype=float), (n,))
        units = [unit] * n if isinstance(unit, str) else list(unit)
        vrs = [
            self.real(f"{name}[{i + 1}]", causality, float(starts[i]), units[i], f"{description}, element {i + 1}", **kw)
            for i in range(n)
        ]
        return slice(vrs[0], vrs[-1] + 1)

    def real_matrix(self, name: str, rows: int, cols: int, causality: str, start, unit: str, description: str, **kw) -> slice:
        """Declare ``name[i,j]`` (row-major, consecutive positions); returns their slice."""
        a = np.broadcast_to(np.asarray(start, dtype=float), (rows, cols))
        vrs = [
            self.real(f"{name}[{i + 1},{j + 1}]", causality, float(a[i, j]), unit, f"{description}, row {i + 1} column {j + 1}", **kw)
            for i in range(rows)
            for j in range(cols)
        ]
        return slice(vrs[0], vrs[-1] + 1)

    def real_array(self, name: str, shape, causality: str, start, unit: str, description: str, **kw) -> slice:
        """Declare a scalar, vector or matrix by shape; returns the slice of its positions."""
        shape = tuple(shape)
        if shape == ():
            p = self.real(name, causality, float(np.asarray(start)), unit, description, **kw)
            return slice(p, p + 1)
        if len(shape) == 1:
            return self.real_vector(name, shape[0], causality, start, unit, description, **kw)
        return self.real_matrix(name, shape[0], shape[1], causality, start, unit, description, **kw)

    def _non_real(self, cls, name, causality, start, description, variability):
        self._other[name] = start
        var = cls(
            name,
            causality=_CAUSALITY[causality],
            variability=_VARIABILITY[variability],
            description=description,
            getter=lambda: self._other[name],
            setter=(lambda v: self._other.__setitem__(name, v)) if causality in ("parameter", "input") else None,
        )
        return self._add(var, -1, {}, variability == "tunable")

    def integer(self, name, start: int, description: str, causality="parameter", variability="fixed") -> int:
        return self._non_real(Integer, name, causality, int(start), description, variability)

    def boolean(self, name, start: bool, description: str, causality="parameter", variability="fixed") -> int:
        return self._non_real(Boolean, name, causality, bool(start), description, variability)

    def string(self, name, start: str, description: str, causality="parameter", variability="fixed") -> int:
        return self._non_real(String, name, causality, str(start), description, variability)

    def finalize(self):
        """Freeze the declarations; call at the end of the subclass ``__init__``."""
        self.values = np.array(self._init_values, dtype=float)
        self._is_real_arr = np.array(self._is_real, dtype=bool)
        self._tunable_arr = np.array(self._tunable, dtype=bool)
        self._fixed_arr = np.array([v.causality == Fmi2Causality.parameter and v.variability == Fmi2Variability.fixed
                                    for v in self.vars.values()], dtype=bool)
        self._pos_arr = np.array(self._pos, dtype=np.intp)
        self._index_cache = {}

    def vr(self, name: str) -> int:
        """Value reference of a variable."""
        return self._names[name]

    def pos(self, name: str) -> int:
        """Position of a Real variable in ``self.values``."""
        return self._pos[self._names[name]]

    def other(self, name: str):
        """Current value of an Integer, Boolean or String variable."""
        return self._other[name]

    # ------------------------------------------------------------------ FMI calls
    def _index(self, vrs):
        """Cached ``(numpy index, any tunable, any fixed)`` for a list of value references
        (the index a slice when the positions are contiguous)."""
        key = tuple(vrs)
        hit = self._index_cache.get(key)
        if hit is not None:
            return hit
        if not key:
            hit = (slice(0, 0), False, False)
        else:
            bad = [v for v in key if not (0 <= v < len(self._is_real) and self._is_real[v])]
            if bad:
                raise TypeError(f"value references {bad} are not Real variables of {type(self).__name__}")
            arr = np.array(key, dtype=np.intp)
            p = self._pos_arr[arr]
            if len(key) == 1 or np.all(np.diff(p) == 1):
                idx = slice(int(p[0]), int(p[-1]) + 1)
            else:
                idx = p
            hit = (idx, bool(self._tunable_arr[arr].any()), bool(self._fixed_arr[arr].any()))
        if len(self._index_cache) < 256:
            self._index_cache[key] = hit
        return hit

    def get_real(self, vrs):
        idx = self._index(vrs)[0]
        if self.in_initialization:
            self.update_initial_outputs()
        return self.values[idx].tolist()

    def set_real(self, vrs, values):
        idx, tunable, fixed = self._index(vrs)
        if fixed and self.initialized:
            self._refuse_fixed(vrs, "fmi2SetReal")
        self.values[idx] = values
        if tunable and self.initialized:
            self.tuned = True

    def set_integer(self, vrs, values):
        if self.initialized:
            self._refuse_fixed(vrs, "fmi2SetInteger")
        super().set_integer(vrs, values)

    def set_boolean(self, vrs, values):
        if self.initialized:
            self._refuse_fixed(vrs, "fmi2SetBoolean")
        super().set_boolean(vrs, values)

    def set_string(self, vrs, values):
        if self.initialized:
            self._refuse_fixed(vrs, "fmi2SetString")
        super().set_string(vrs, values)

    def _refuse_fixed(self, vrs, function: str):
        """After initialization only inputs and tunable parameters may be set (FMI 2.0)."""
        for vr in vrs:
            var = self.vars.get(vr)
            if var is not None and var.causality == Fmi2Causality.parameter \
                    and var.variability == Fmi2Variability.fixed:
                raise TypeError(f"{var.name} (value reference {vr}) is a fixed parameter: it can be set only before "
                                f"fmi2ExitInitializationMode, not in step mode ({function})")

    def enter_initialization_mode(self):
        self.in_initialization = True

    def exit_initialization_mode(self):
        self.in_initialization = False
        with one_blas_thread():
            self.initialize()
        self.initialized = True

    def do_step(self, current_time: float, step_size: float) -> bool:
        err = self.step(current_time, step_size)
        if err is None:
            return True
        # False: the FMI layer returns fmi2Discard (the step is refused, the run can end cleanly)
        self.log(err, status=Fmi2Status.discard, category="logStatusDiscard")
        return False

    def _pyfmu_real_access(self):
        """In-place access to the Real values for the project's FMI layer (``fmus/pyfmu``).

        Returns ``(values, address, length, positions, settable, fixed, names)``: the
        float64 array ``self.values``, its data address and length, the position of each
        value reference's value in it (-1: not a Real), whether the layer may write it in
        place (inputs: ``set_real`` does nothing else for them), whether it is a fixed
        parameter (the layer refuses to set it after initialization, naming it) and the
        variables' names. The layer then reads
        Reals in step mode and writes inputs without calling into Python, with the
        same values ``get_real``/``set_real`` would give. ``self.values`` is never
        rebound after :meth:`finalize` (state restore writes into it), so the address
        stays valid while the layer holds the array.
        """
        v = self.values
        assert v.dtype == np.float64 and v.flags["C_CONTIGUOUS"] and v.flags["WRITEABLE"]
        settable = [var.causality == Fmi2Causality.input and self._pos[vr] >= 0 for vr, var in self.vars.items()]
        names = tuple(var.name for var in self.vars.values())
        return v, v.ctypes.data, int(v.size), list(self._pos), settable, self._fixed_arr.tolist(), names

    # ------------------------------------------------------------------ hooks
    def initialize(self):
        """Leave initialization mode: validate parameters, build the model."""

    def update_initial_outputs(self):
        """Recompute outputs from parameters and inputs while in initialization mode."""

    def step(self, t: float, h: float) -> Optional[str]:
        raise NotImplementedError

    def internal_state(self) -> dict:
        """Internal (non-variable) state as JSON-able values, for FMU state save/restore."""
        return {}

    def restore_internal_state(self, state: dict):
        pass

    # ------------------------------------------------------------------ refusals
    def refuse(self, err: Exception):
        """Refuse to initialise (or go on) by raising ``err``.

        Put the parameter, its value and the valid range in the exception text:
        pythonfmu logs the exception's repr. (Logging in the same callback before
        raising makes pythonfmu 0.7.0 report "unknown error" instead.)

        Under the project's FMI layer (``fmus/pyfmu``, the binary ``stewart-cosim build``
        compiles) the exception becomes fmi2Error with its text in the log. Under
        pythonfmu's own binary (a build without a C compiler) it is fmi2Fatal, and this
        method also compensates a pythonfmu 0.7.0 bug: on an exception from a Python
        callback, its C++ layer (``PySlaveInstance::handle_py_exception`` ->
        ``cleanPyObject``) drops its references to the slave instance, its log queue
        and the slave class, and ``fmi2FreeInstance`` drops them a second time; the
        host process then crashes at a later garbage collection or instantiation
        (measured: after 2 to 16 refusals in one process). One extra reference to
        each, taken just before raising, balances the counts when the importer frees
        the instance, and only leaks the instance if it does not.
        """
        if not self._hosted_by_pyfmu():
            for obj in (self, self.log_queue, type(self)):
                ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))
        raise err

    def _hosted_by_pyfmu(self) -> bool:
        """True when the FMU's binary is the project's FMI layer (``fmus/pyfmu``), which
        releases nothing twice, rather than pythonfmu's (a build without a C compiler)."""
        import os

        return bool(self.resources) and os.path.exists(os.path.join(self.resources, "pyfmu.cfg"))

    # ------------------------------------------------------------------ helpers
    def first_nonfinite(self, s: slice) -> Optional[str]:
        """Name of the first non-finite Real in the position slice ``s``, or None."""
        block = self.values[s]
        if np.isfinite(block).all():
            return None
        i = int(np.flatnonzero(~np.isfinite(block))[0])
        return self._pos_name.get(s.start + i, f"internal[{s.start + i}]")

    def changed_in(self, s: slice) -> List[str]:
        """Names of the variables at the positions of slice ``s`` whose values differ from their start values."""
        start = np.asarray(self._init_values[s.start:s.stop])
        now = self.values[s]
        differ = ~((now == start) | (np.isnan(now) & np.isnan(start)))
        return [self._pos_name[s.start + int(i)] for i in np.flatnonzero(differ) if s.start + int(i) in self._pos_name]

    def model_failure(self, error: Exception, s: slice, what: str):
        """``(name, value, valid)`` for a ``ParameterError`` that refuses a model which cannot be built (a
        singular matrix, no equilibrium): it names the parameters of slice ``s`` changed from their start
        values, the first as the culprit."""
        changed = self.changed_in(s)
        name = changed[0] if changed else (self.names_in(s) or ["?"])[0]
        listed = ", ".join(f"{n} = {float(self.values[self.pos(n)])!r}" for n in changed[:5]) or "none"
        return (name, float(self.values[self.pos(name)]) if name != "?" else None,
                f"{what} ({type(error).__name__}: {error}); parameters changed from their start values: {listed}")

    def names_in(self, s: slice) -> List[str]:
        """Names of the variables at the positions of slice ``s``."""
        return [self._pos_name[p] for p in range(s.start, s.stop) if p in self._pos_name]

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self):
        return {
            "values": self.values.tolist(),
            "other": dict(self._other),
            "flags": [self.in_initialization, self.initialized, self.tuned],
            "internal": self.internal_state(),
        }

    def _set_fmu_state(self, state):
        self.values[:] = state["values"]
        self._other.update(state["other"])
        self.in_initialization, self.initialized, self.tuned = state["flags"]
        self.restore_internal_state(state["internal"])

    # ------------------------------------------------------------------ model description
    def to_xml(self, model_options: Dict[str, str] = dict()) -> Element:
        root = super().to_xml(model_options)
        children = list(root)
        # UnitDefinitions go right after CoSimulation (FMI 2.0 XSD sequence)
        used = sorted({m["unit"] for m in self._meta.values() if m.get("unit")})
        units = Element("UnitDefinitions")
        for u in used:
            ue = SubElement(units, "Unit", {"name": u})
            exps = UNIT_DEFINITIONS[u]
            SubElement(ue, "BaseUnit", {k: str(v) for k, v in exps.items()})
        cs_index = next(i for i, c in enumerate(children) if c.tag == "CoSimulation")
        root.insert(cs_index + 1, units)
        # a DefaultExperiment a default run works with (fmpy.simulate_fmu(fmu) with no arguments):
        # start, stop and, where the slave has one, its step
        de = root.find("DefaultExperiment")
        if de is None:
            de = Element("DefaultExperiment")
            mv = list(root).index(root.find("ModelVariables"))
            root.insert(mv, de)
        de.set("startTime", repr(float(self.default_start_time)))
        de.set("stopTime", repr(float(self.default_stop_time)))
        if self.default_step_size is not None:
            de.set("stepSize", repr(float(self.default_step_size)))
        # units, min, max on the Real elements; start values with round-trip precision
        # (pythonfmu writes 16 significant digits, one short of a double's 17)
        for sv in root.find("ModelVariables"):
            vr = int(sv.get("valueReference"))  # pythonfmu: vr = declaration index
            meta = self._meta.get(vr, {})
            real = sv.find("Real")
            if real is None:
                continue
            if real.get("start") is not None and self._pos[vr] >= 0:
                real.set("start", repr(float(self.values[self._pos[vr]])))
            if meta.get("unit") and meta["unit"] != "1":
                real.set("unit", meta["unit"])
            for key in ("min", "max"):
                if meta.get(key) is not None:
                    real.set(key, repr(float(meta[key])))
        # honest ModelStructure
        index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        outputs = [v.name for v in self.vars.values() if v.causality == Fmi2Causality.output]
        ms = root.find("ModelStructure")
        for child in list(ms):
            ms.remove(child)
        if outputs:
            out_el = SubElement(ms, "Outputs")
            for name in outputs:
                deps = sorted(index[d] for d in self.output_dependencies.get(name, []))
                SubElement(out_el, "Unknown", {"index": str(index[name]), "dependencies": " ".join(map(str, deps))})
            init_el = SubElement(ms, "InitialUnknowns")
            for name in outputs:
                deps = sorted(index[d] for d in self.initial_dependencies.get(name, []))
                SubElement(init_el, "Unknown", {"index": str(index[name]), "dependencies": " ".join(map(str, deps))})
        return root
