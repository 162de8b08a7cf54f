"""One FMI 2.0 co-simulation instance: raw calls, status checks, log capture, typed values.

:class:`FMUInstance` sits on FMPy's :class:`fmpy.fmi2.FMU2Slave` (which loads the
shared library and types the C functions) but calls the raw ctypes functions in
``FMU2Slave._functions`` itself, so that the master checks every status, knows the
simulated time of every failing call and never pays FMPy's per-call list
conversion in the hot loop. The FMU's log messages are collected through a logger
callback of our own (formatted by FMPy's native logger proxy) into a bounded
buffer, forwarded to the :mod:`logging` logger ``cosim.fmu.<component>``, and
attached to :class:`~cosim.errors.FMICallError`.

The instance tracks its FMI state so that cleanup keeps to the FMI 2.0 calling
sequence also after errors: ``fmi2Terminate`` only where the standard allows it
(step mode, or after ``fmi2Discard``), never after ``fmi2Error`` or ``fmi2Fatal``;
then ``fmi2FreeInstance``.
"""
from __future__ import annotations

import ctypes
import itertools
import logging
import math
import weakref
from collections import deque
from ctypes import POINTER, byref, c_char_p, c_double, c_int, c_uint
from typing import Any, Deque, Dict, List, Optional, Sequence, Tuple

import numpy as np

from cosim.errors import STATUS_NAMES, CosimError, FMICallError

__all__ = ["FMUInstance", "LOG_LABELS"]

LOG_LABELS = {0: "OK", 1: "WARNING", 2: "DISCARD", 3: "ERROR", 4: "FATAL", 5: "PENDING"}
_PY_LEVEL = {0: logging.DEBUG, 1: logging.WARNING, 2: logging.WARNING, 3: logging.ERROR, 4: logging.CRITICAL}

# --------------------------------------------------------------------------- log routing
# FMPy's native logger proxy (fmpy/logging, which formats the variadic arguments
# ctypes cannot receive) keeps ONE Python logger in a C global: every
# addLoggerProxy() call replaces it for all FMU instances in the process. So all
# instances share one dispatcher that routes by the componentEnvironment pointer
# each instance registers; the dispatcher is re-installed before every run.
_ROUTES: "weakref.WeakValueDictionary[int, FMUInstance]" = weakref.WeakValueDictionary()
_ENV_IDS = itertools.count(1)
_unrouted = logging.getLogger("cosim.fmu")


def _dispatch(env, instance_name, status, category, message) -> None:
    try:
        inst = _ROUTES.get(env or 0)
        if inst is not None:
            inst._on_log(instance_name, status, category, message)
        else:  # an FMU instantiated by other code (e.g. fmpy.simulate_fmu) after our proxy was installed
            _unrouted.log(_PY_LEVEL.get(status, logging.ERROR), "[%s] %s",
                          (instance_name or b"?").decode("utf-8", "replace"),
                          (message or b"").decode("utf-8", "replace"))
    except Exception:  # a callback must never raise into C
        pass


_DISPATCH = None


def _callbacks(env_id: int):
    """An fmi2CallbackFunctions struct routed to ``env_id``, with FMPy's formatting proxy."""
    global _DISPATCH
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE)

    if _DISPATCH is None:
        _DISPATCH = fmi2CallbackLoggerTYPE(_dispatch)
    cb = fmi2CallbackFunctions()
    cb.logger = _DISPATCH
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = env_id
    try:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(byref(cb))  # also makes _DISPATCH the proxy's target
    except Exception as e:  # pragma: no cover - platform without the native proxy
        _unrouted.warning("FMPy's logger proxy is unavailable (%s); FMU messages keep their format codes", e)
    return cb


def install_log_dispatcher() -> None:
    """Make the shared dispatcher FMPy's proxy target again (other code may have replaced it)."""
    _callbacks(0)


# FMI states tracked for a legal cleanup
INSTANTIATED, INITIALIZING, STEPPING, STEP_FAILED, ERROR, FATAL, TERMINATED, FREED, ABANDONED = (
    "instantiated", "initializing", "stepping", "step-failed", "error", "fatal", "terminated", "freed", "abandoned")

#: generation tools whose FMUs must not even be freed after fmi2Fatal. pythonfmu 0.7.0's
#: handle_py_exception releases the slave's class, instance and log queue, and its
#: destructor (run by fmi2FreeInstance) releases them again: the double Py_DECREF frees
#: objects still referenced and the interpreter segfaults later, in the garbage
#: collector. FMI 2.0 itself allows no further call after fmi2Fatal; such an instance is
#: left allocated (and its library loaded) instead.
NO_FREE_AFTER_FATAL = ("PythonFMU",)
_VALUE_FUNCTIONS = frozenset(f"fmi2{op}{t}" for op in ("Get", "Set") for t in ("Real", "Integer", "Boolean", "String"))


class FMUInstance:
    """An instantiated FMI 2.0 co-simulation FMU.

    Parameters
    ----------
    name : str
        Instance (component) name, used as ``instanceName`` and in messages.
    model_description : fmpy.model_description.ModelDescription
        The FMU's model description.
    unzipdir : str
        Folder the FMU was extracted to (shared by instances of the same FMU).
    log_capacity : int, optional
        Number of log lines kept (oldest dropped first).
    out_of_process : bool, optional
        The binary in ``unzipdir`` is the proxy of :mod:`cosim.fmi.proxy` (the FMU runs in
        a child process): freeing it is always safe, also after fmi2Fatal.

    Attributes
    ----------
    variables : dict
        ``{name: ModelVariable}``.
    state : str
        The FMI state: instantiated, initializing, stepping, step-failed, error,
        fatal, terminated or freed.
    component : ctypes.c_void_p
        The fmi2Component handle, for raw calls.
    functions : dict
        The raw ctypes FMI functions (``functions["fmi2DoStep"]`` ...).
    """

    #: ``functions`` are the FMU's own C functions (a compiled loop may call their pointers);
    #: False for adapters whose functions are Python (cosim.fmi.fmi2_me)
    native_pointers = True

    def __init__(self, name: str, model_description, unzipdir: str, log_capacity: int = 500,
                 out_of_process: bool = False):
        self.name = name
        self.out_of_process = out_of_process
        self.model_description = model_description
        self.unzipdir = str(unzipdir)
        self.variables = {v.name: v for v in model_description.modelVariables}
        self.log: Deque[str] = deque(maxlen=log_capacity)
        self.state: Optional[str] = None
        self._fmu = None
        self._callbacks = None
        self.component = None
        self.functions: Dict[str, Any] = {}
        self._logger = logging.getLogger(f"cosim.fmu.{name}")
        #: lifecycle calls made (not the per-step ones), e.g. to check the calling sequence
        self.lifecycle: List[str] = []

    def __repr__(self) -> str:
        return f"FMUInstance({self.name!r}, state={self.state!r})"

    # ------------------------------------------------------------------ logging
    def _on_log(self, instance_name, status, category, message) -> None:
        try:
            text = message.decode("utf-8", "replace") if message else ""
            cat = category.decode("utf-8", "replace") if category else ""
            line = f"[{LOG_LABELS.get(status, status)}]" + (f" {cat}:" if cat else "") + f" {text}"
            self.log.append(line)
            self._logger.log(_PY_LEVEL.get(status, logging.ERROR), "%s", line)
        except Exception:  # a callback must never raise into C
            pass

    def log_lines(self) -> List[str]:
        """The collected log lines, oldest first."""
        return list(self.log)

    # ------------------------------------------------------------------ lifecycle
    def instantiate(self) -> None:
        """Load the library and call ``fmi2Instantiate`` (with logging on).

        pythonfmu forwards log messages only when ``loggingOn`` is true, so the
        instance is always created with logging on.
        """
        from fmpy.fmi2 import FMU2Slave

        md = self.model_description
        self._env_id = next(_ENV_IDS)
        _ROUTES[self._env_id] = self
        self._callbacks = _callbacks(self._env_id)
        try:
            self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzipdir,
                                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        except Exception as e:
            raise CosimError(f"component {self.name!r}: cannot load the FMU's shared library: {e}") from e
        self.functions = self._fmu._functions
        from fmpy.fmi2 import fmi2CoSimulation
        import pathlib

        resources = pathlib.Path(self.unzipdir, "resources").as_uri()
        handle = self.functions["fmi2Instantiate"](
            self.name.encode("utf-8"), fmi2CoSimulation, md.guid.encode("utf-8"), resources.encode("utf-8"),
            byref(self._callbacks), 0, 1)
        if not handle:
            self._fmu.freeLibrary()
            self._fmu = None
            raise FMICallError(self.name, "fmi2Instantiate", 3, None, self.log_lines())
        # a c_void_p object: passed to the raw functions without per-call conversion
        self.component = ctypes.c_void_p(handle)
        self._fmu.component = handle
        self.lifecycle.append("fmi2Instantiate")
        self.state = INSTANTIATED

    def call(self, function: str, *args, time: Optional[float] = None, step_index: Optional[int] = None) -> int:
        """Call a raw FMI function and check its status.

        Returns the status (0 OK or 1 warning). On fmi2Discard, fmi2Error or
        fmi2Fatal records the new state and raises :class:`FMICallError`.
        """
        status = self.functions[function](self.component, *args)
        if function not in _VALUE_FUNCTIONS:
            self.lifecycle.append(function)
        if status > 1:
            self.fail(function, status, time, step_index)
        return status

    def fail(self, function: str, status: int, time: Optional[float], step_index: Optional[int] = None):
        """Record a failed call's state and raise the :class:`FMICallError` for it."""
        self.mark_failed(status)
        raise FMICallError(self.name, self.fmi_name(function), status, time, self.log_lines(), step_index=step_index)

    def fmi_name(self, function: str) -> str:
        """The name of the FMU function behind an entry of :attr:`functions` (here the same);
        adapters over other FMI versions name the function they actually called."""
        return function

    def asks_to_terminate(self) -> bool:
        """After a discarded ``fmi2DoStep``: does the FMU ask to end the simulation?
        (``fmi2GetBooleanStatus(fmi2Terminated)``, FMI 2.0 section 4.2.3.)"""
        f = self.functions.get("fmi2GetBooleanStatus")
        if f is None or self.component is None:
            return False
        value = ctypes.c_int(0)
        try:
            status = f(self.component, 3, ctypes.byref(value))  # fmi2Terminated
        except Exception:  # an FMU without the function, or one that refuses the call
            return False
        return status <= 1 and bool(value.value)

    def last_successful_time(self) -> Optional[float]:
        """After a discarded ``fmi2DoStep``: the time the FMU reached inside the step
        (``fmi2GetRealStatus(fmi2LastSuccessfulTime)``, FMI 2.0 section 4.2.3), or None
        when it does not say (the call is missing, refused, or gives no finite number)."""
        f = self.functions.get("fmi2GetRealStatus")
        if f is None or self.component is None:
            return None
        value = ctypes.c_double(math.nan)
        try:
            status = f(self.component, 2, ctypes.byref(value))  # fmi2LastSuccessfulTime
        except Exception:  # an FMU without the function, or one that refuses the call
            return None
        return value.value if status <= 1 and math.isfinite(value.value) else None

    def mark_failed(self, status: int) -> None:
        """Move to the FMI state a failing status leaves the instance in."""
        if status == 2:
            self.state = STEP_FAILED if self.state == STEPPING else ERROR
        elif status == 3:
            self.state = ERROR
        elif status >= 4:
            self.state = FATAL

    def setup_experiment(self, start_time: float, stop_time: Optional[float] = None,
                         tolerance: Optional[float] = None) -> None:
        """``fmi2SetupExperiment``: the tolerance and the stop time defined if given."""
        self.call("fmi2SetupExperiment", 0 if tolerance is None else 1, 0.0 if tolerance is None else float(tolerance),
                  float(start_time), 0 if stop_time is None else 1, 0.0 if stop_time is None else float(stop_time),
                  time=start_time)

    def enter_initialization_mode(self, time: Optional[float] = None) -> None:
        """``fmi2EnterInitializationMode``."""
        self.call("fmi2EnterInitializationMode", time=time)
        self.state = INITIALIZING

    def exit_initialization_mode(self, time: Optional[float] = None) -> None:
        """``fmi2ExitInitializationMode``."""
        self.call("fmi2ExitInitializationMode", time=time)
        self.state = STEPPING

    def reset(self) -> None:
        """``fmi2Reset``: back to the instantiated state with the FMU's start values."""
        self.call("fmi2Reset")
        self.state = INSTANTIATED

    def terminate(self, time: Optional[float] = None) -> None:
        """``fmi2Terminate`` if the FMI state allows it (step mode or after a discarded step)."""
        if self.state in (STEPPING, STEP_FAILED):
            status = self.functions["fmi2Terminate"](self.component)
            self.lifecycle.append("fmi2Terminate")
            if status > 1:
                self.mark_failed(status)
                self._logger.error("fmi2Terminate of %s returned %s", self.name, STATUS_NAMES.get(status, status))
            else:
                self.state = TERMINATED

    def free(self) -> None:
        """``fmi2FreeInstance`` and unload the library (safe to call twice)."""
        if self._fmu is None or self.state == FREED:
            return
        try:
            if self.component:
                self.functions["fmi2FreeInstance"](self.component)
                self.lifecycle.append("fmi2FreeInstance")
        finally:
            self.state = FREED
            self.component = None
            try:
                self._fmu.freeLibrary()
            except Exception as e:  # pragma: no cover
                self._logger.warning("freeing the library of %s failed: %s", self.name, e)
            self._fmu = None

    def shutdown(self, allow_calls: bool = True) -> None:
        """End the instance legally: terminate where allowed, then free.

        After fmi2Fatal only ``fmi2FreeInstance`` is called, and not even that for
        FMUs generated by a tool in :data:`NO_FREE_AFTER_FATAL` (pythonfmu), which
        corrupt the interpreter's memory when freed after a fatal error.

        Parameters
        ----------
        allow_calls : bool
            False after another instance of the same FMU returned fmi2Fatal: then
            only ``fmi2FreeInstance`` is called.
        """
        if self.state in (None, FREED, ABANDONED):
            return
        if self.state == FATAL and not self.out_of_process:  # the proxy frees in its own process
            tool = self.model_description.generationTool or ""
            if tool.startswith(NO_FREE_AFTER_FATAL):
                self._logger.warning(
                    "%s: not calling fmi2FreeInstance after fmi2Fatal (%s double-releases its Python objects "
                    "there); the instance is left allocated", self.name, tool)
                self.state = ABANDONED
                self.component = None
                self._fmu = None
                return
        if allow_calls and self.state != FATAL:
            self.terminate()
        self.free()

    # ------------------------------------------------------------------ typed access (slow path)
    def set_values(self, items: Sequence[Tuple[Any, Any]], time: Optional[float] = None) -> None:
        """Set variables of any type: ``[(ModelVariable, value), ...]``, one call per type."""
        groups: Dict[str, List[Tuple[int, Any]]] = {}
        for v, value in items:
            t = "Integer" if v.type == "Enumeration" else v.type
            groups.setdefault(t, []).append((v.valueReference, value))
        for t, pairs in groups.items():
            n = len(pairs)
            vr = (c_uint * n)(*[p[0] for p in pairs])
            if t == "Real":
                values = (c_double * n)(*[float(p[1]) for p in pairs])
            elif t == "Integer":
                values = (c_int * n)(*[int(p[1]) for p in pairs])
            elif t == "Boolean":
                values = (c_int * n)(*[1 if p[1] else 0 for p in pairs])
            elif t == "String":
                values = (c_char_p * n)(*[str(p[1]).encode("utf-8") for p in pairs])
            else:
                raise CosimError(f"component {self.name!r}: cannot set variables of type {t}")
            self.call(f"fmi2Set{t}", vr, n, values, time=time)

    def get_values(self, variables: Sequence[Any], time: Optional[float] = None) -> List[Any]:
        """Get variables of any type, returned as Python values in the given order."""
        out: List[Any] = [None] * len(variables)
        groups: Dict[str, List[Tuple[int, Any]]] = {}
        for i, v in enumerate(variables):
            t = "Integer" if v.type == "Enumeration" else v.type
            groups.setdefault(t, []).append((i, v))
        for t, pairs in groups.items():
            n = len(pairs)
            vr = (c_uint * n)(*[v.valueReference for _, v in pairs])
            ctype = {"Real": c_double, "Integer": c_int, "Boolean": c_int, "String": c_char_p}.get(t)
            if ctype is None:
                raise CosimError(f"component {self.name!r}: cannot get variables of type {t}")
            values = (ctype * n)()
            self.call(f"fmi2Get{t}", vr, n, values, time=time)
            for (i, _), x in zip(pairs, values):
                if t == "Boolean":
                    x = bool(x)
                elif t == "String":
                    x = x.decode("utf-8") if x is not None else ""
                out[i] = x
        return out


def vr_array(vrs: Sequence[int]):
    """A ctypes ``fmi2ValueReference`` array."""
    return (c_uint * len(vrs))(*vrs)


def double_pointer(array: np.ndarray, offset: int = 0):
    """A ``double*`` into a C-contiguous float64 numpy array, ``offset`` elements in."""
    assert array.dtype == np.float64 and array.flags["C_CONTIGUOUS"]
    return ctypes.cast(array.ctypes.data + 8 * offset, POINTER(c_double))


def int_pointer(array: np.ndarray):
    """An ``int*`` to a C-contiguous int32 numpy array."""
    assert array.dtype == np.int32 and array.flags["C_CONTIGUOUS"]
    return ctypes.cast(array.ctypes.data, POINTER(c_int))
