"""FMI 3.0 model-exchange components: the master integrates them as it does FMI 2.0 ones.

:class:`FMI3ModelExchangeInstance` joins the two adapters the master already has: the
integration and event handling of :class:`cosim.fmi.fmi2_me.ModelExchangeInstance`
(fixed-step RK4 substeps or CVODE; time, state, step and input events; the same
settings, checks and refusals) and the variable mapping of
:class:`cosim.fmi.fmi3.FMI3Instance` (FMI 3.0 variables seen as FMI 2.0 scalars, arrays as
``name[i]``; the FMU's description is :func:`cosim.fmi.fmi3.flat_model_description`'s, whose
``derivatives`` name one flat element per continuous state). The integrator calls the
FMI 3.0 functions through FMI 2.0-signature entries (``fmi2GetDerivatives`` is
``fmi3GetContinuousStateDerivatives``, ``fmi2NewDiscreteStates`` is
``fmi3UpdateDiscreteStates``, ...); the instance's lifecycle and the adapter's messages
name the FMI 3.0 functions (the master's ``fmi2DoStep`` stays as the master's loops
call it).

FMI 3.0 differences taken into account: ``fmi3ExitInitializationMode`` enters event
mode as in FMI 2.0; ``fmi3CompletedIntegratorStep`` is called only if the FMU says
``needsCompletedIntegratorStep="true"`` (FMI 3.0's default is false); the FMU is
instantiated with ``fmi3InstantiateModelExchange`` (logging on, not visible).

Variables as for FMI 3.0 co-simulation (:mod:`cosim.fmi.fmi3`): every integer type from Int8 to
UInt64 is an Integer with its range checked both ways, Binary variables are left out. Not
supported, refused at set-up naming the component and the variable: clocks and clocked
variables, String arrays, structural parameters other than fixed array dimensions. Refused
while running, as for FMI 2.0: ``terminateSimulation`` and ``fmi3Discard`` from the
derivatives or event indicators.
"""
from __future__ import annotations

import ctypes
import pathlib
import re
from ctypes import byref, c_bool, c_double
from typing import Any, Dict, Optional

from cosim.errors import CosimError, FMICallError
from cosim.fmi.fmi3 import _FMI3_NAMES, FlatModelDescription, FMI3Instance
from cosim.fmi.fmi2 import INSTANTIATED
from cosim.fmi.fmi2_me import ModelExchangeInstance, ModelExchangeSettings

__all__ = ["FMI3ModelExchangeInstance"]

#: the FMI 3.0 function behind each FMI 2.0 name the integrator uses (messages, lifecycle)
_ME_NAMES = {
    "fmi2SetTime": "fmi3SetTime",
    "fmi2GetContinuousStates": "fmi3GetContinuousStates",
    "fmi2SetContinuousStates": "fmi3SetContinuousStates",
    "fmi2GetDerivatives": "fmi3GetContinuousStateDerivatives",
    "fmi2GetEventIndicators": "fmi3GetEventIndicators",
    "fmi2GetNominalsOfContinuousStates": "fmi3GetNominalsOfContinuousStates",
    "fmi2EnterEventMode": "fmi3EnterEventMode",
    "fmi2NewDiscreteStates": "fmi3UpdateDiscreteStates",
    "fmi2EnterContinuousTimeMode": "fmi3EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep": "fmi3CompletedIntegratorStep",
}
_NAMES = {**{k: v for k, v in _FMI3_NAMES.items() if k != "fmi2DoStep"}, **_ME_NAMES,
          "fmi2Discard": "fmi3Discard"}
_NAME_RE = re.compile(r"\b(" + "|".join(sorted(map(re.escape, _NAMES), key=len, reverse=True)) + r")\b")


def _fmi3_names(text: str) -> str:
    return _NAME_RE.sub(lambda m: _NAMES[m.group(1)], text)


class FMI3ModelExchangeInstance(ModelExchangeInstance, FMI3Instance):
    """An FMI 3.0 model-exchange FMU that the master steps like a co-simulation one.

    Parameters
    ----------
    name, unzipdir, log_capacity, settings
        As :class:`~cosim.fmi.fmi2_me.ModelExchangeInstance`.
    model_description : FlatModelDescription
        The FMU's FMI 2.0 view (:func:`cosim.fmi.fmi3.flat_model_description`).
    """

    fmi_version = "3.0"

    def __init__(self, name: str, model_description: FlatModelDescription, unzipdir: str, log_capacity: int = 500,
                 settings: Optional[ModelExchangeSettings] = None):
        super().__init__(name, model_description, unzipdir, log_capacity, settings)
        self._step_events = bool(model_description.modelExchange.needsCompletedIntegratorStep)
        self._flags = tuple(c_bool() for _ in range(5)) + (c_double(),)
        self._flag_refs = tuple(byref(x) for x in self._flags)

    def __repr__(self) -> str:
        return f"FMI3ModelExchangeInstance({self.name!r}, state={self.state!r}, solver={self.settings.solver!r})"

    def _refuse(self, function: str, text: str, status: int = 3):
        super()._refuse(_fmi3_names(function), _fmi3_names(text), status)

    def fmi_name(self, function: str) -> str:
        """A value call that failed: the FMI 3.0 function of the type it failed on (``fmi3GetUInt32``); else as
        :meth:`ModelExchangeInstance.fmi_name <cosim.fmi.fmi2_me.ModelExchangeInstance.fmi_name>`."""
        return self._failed_as.get(function) or super().fmi_name(function)

    # ------------------------------------------------------------------ lifecycle
    def instantiate(self) -> None:
        """Load the library (FMPy's ``FMU3Model``) and call ``fmi3InstantiateModelExchange``."""
        from fmpy.fmi3 import FMU3Model, fmi3LogMessageCallback

        md = self.model_description
        try:
            self._fmu = FMU3Model(guid=md.guid, unzipDirectory=self.unzipdir,
                                  modelIdentifier=md.modelExchange.modelIdentifier, instanceName=self.name)
        except Exception as e:
            raise CosimError(f"component {self.name!r}: cannot load the FMI 3.0 FMU's shared library: {e}") from e
        f3 = self.fmi3 = self._fmu._functions
        self._log_callback = fmi3LogMessageCallback(self._log_message)
        resources = str(pathlib.Path(self.unzipdir, "resources")) + "/"
        handle = f3["fmi3InstantiateModelExchange"](self.name.encode("utf-8"), md.guid.encode("utf-8"),
                                                    resources.encode("utf-8"), False, True, None, self._log_callback)
        if not handle:
            self._fmu.freeLibrary()
            self._fmu = None
            raise FMICallError(self.name, "fmi3InstantiateModelExchange", 3, None, self.log_lines())
        self.component = ctypes.c_void_p(handle)
        self._fmu.component = handle
        raw: Dict[str, Any] = self._fmi2_functions()
        del raw["fmi2DoStep"]  # co-simulation's; the integrator's comes from ModelExchangeInstance
        for fmi2, fmi3 in _ME_NAMES.items():
            if fmi2 not in ("fmi2NewDiscreteStates", "fmi2CompletedIntegratorStep"):  # same signatures
                raw[fmi2] = f3[fmi3]
        self._install(raw)
        self.lifecycle.append("fmi3InstantiateModelExchange")
        self.state = INSTANTIATED

    # ------------------------------------------------------------------ the calls that differ from FMI 2.0
    def _new_discrete_states(self):
        need, terminate, nominals, values, defined, nxt = self._flags
        self._call_raw_fmi3("fmi3UpdateDiscreteStates", *self._flag_refs)
        return _EventInfo(need.value, terminate.value, values.value, nominals.value, defined.value, nxt.value)

    def _completed_integrator_step(self):
        enter, terminate = self._flags[0], self._flags[1]
        self._call_raw_fmi3("fmi3CompletedIntegratorStep", True, self._flag_refs[0], self._flag_refs[1])
        return bool(enter.value), bool(terminate.value)

    def _call_raw_fmi3(self, function: str, *args) -> int:
        s = self.fmi3[function](self.component, *args)
        if s > 1:
            self._refuse(function, f"{function} returned {('discard', 'error', 'fatal')[min(s, 4) - 2]} at t = "
                                   f"{self._time!r} s", s)
        return s


class _EventInfo:
    """fmi3UpdateDiscreteStates' outputs under the names of FMI 2.0's event info."""

    __slots__ = ("newDiscreteStatesNeeded", "terminateSimulation", "valuesOfContinuousStatesChanged",
                 "nominalsOfContinuousStatesChanged", "nextEventTimeDefined", "nextEventTime")

    def __init__(self, *values):
        for name, v in zip(self.__slots__, values):
            setattr(self, name, v)
