"""FMI 2.0 model-exchange components: the master integrates them over each communication step.

(FMI 3.0 model-exchange components: :mod:`cosim.fmi.fmi3_me`, the same integration
and events over FMI 3.0's functions.)

:class:`ModelExchangeInstance` is an adapter that gives an FMI 2.0 model-exchange FMU the
interface of a co-simulation :class:`~cosim.fmi.fmi2.FMUInstance`: the same lifecycle
methods, states and error handling, and a ``functions`` dict whose ``fmi2SetReal``,
``fmi2GetReal``, ``fmi2DoStep`` (and Integer/Boolean) entries take the arguments of
FMPy's raw ctypes functions (``(component, vr, n, values)`` and ``(component, t, h,
noSetFMUStatePriorToCurrentPoint)``) and return an FMI status. The master's stepping
loops therefore run it unchanged. Its ``fmi2DoStep`` is Python, not a C function:
:attr:`ModelExchangeInstance.native_pointers` is ``False`` so that a compiled loop knows
to leave such a component to the Python loop.

Inputs are held over a communication step as they were set at its start (what a
co-simulation FMU does with inputs it is given once per step). A component that needs a
finer hold implements it inside the FMU: our model-exchange plant evaluates the base
motion's Taylor polynomial about the time it was set, at every time the integrator asks
for (``fmus/INTERFACE.md``), exactly as its co-simulation twin does in ``doStep``.

Solvers (:class:`ModelExchangeSettings`, per component)
-------------------------------------------------------
``"fixed-step"`` (default)
    The classical fourth-order Runge-Kutta method with ``substeps`` equal steps per
    communication step: deterministic, and the same arithmetic as the native plant's
    ``plant_core_step`` (``fmus/native/plant_core.c``), so the model-exchange plant with
    the same substeps gives the co-simulation plant's numbers.
``"cvode"``
    SUNDIALS CVODE (BDF, dense Newton) through FMPy's :mod:`fmpy.sundials`, for stiff
    models: relative tolerance ``rtol``, absolute tolerance ``rtol`` times each state's
    nominal value (FMPy's choice); restarted at every communication point (the inputs may
    jump there) and after every event.

Events (FMI 2.0, section 3.1)
-----------------------------
- **time events**: the integrator stops at ``nextEventTime`` (a substep is cut short
  there) and the event is handled at that time;
- **state events**: an event indicator that changes its domain (``z > 0`` to
  ``z <= 0`` or back) over a substep is located by bisection of the substep until the
  bracket is shorter than ``event_tolerance`` seconds (default 1e-10 s); the event is
  handled at the bracket's right end, where the indicator has crossed. CVODE locates
  roots itself (to about 100 unit roundoffs of the time);
- **step events**: ``fmi2CompletedIntegratorStep`` after every substep (unless the FMU
  says ``completedIntegratorStepNotNeeded``); ``enterEventMode`` handles an event there;
- **input events**: an indicator that changes its domain when the inputs are set at a
  communication point is an event at that point;
- at an event: ``fmi2EnterEventMode``, ``fmi2NewDiscreteStates`` until
  ``newDiscreteStatesNeeded`` is false (at most ``max_event_iterations`` times),
  ``fmi2EnterContinuousTimeMode``, the states read again if
  ``valuesOfContinuousStatesChanged``, the nominals if
  ``nominalsOfContinuousStatesChanged`` (CVODE's tolerances follow them), the next time
  event taken from the event info. An Integer or Boolean input set between steps is set
  in event mode, followed by the same iteration.

Refused, with an :class:`~cosim.errors.FMICallError` naming the component, the time and
the feature (results recorded before are kept): ``terminateSimulation`` from the FMU; an
event iteration that does not settle; more than ``max_events`` events in one
communication step (chattering); ``fmi2Discard`` from ``fmi2GetDerivatives`` or
``fmi2GetEventIndicators`` (the FMU asks the integrator to retry with a smaller step,
which neither solver here does). Asking for model exchange for an FMU that has none is a
:class:`~cosim.errors.CosimError` at set-up.

Choosing model exchange
-----------------------
An FMU that offers model exchange only is always integrated here. An FMU that offers
both kinds runs as co-simulation unless model exchange is asked for, by the component's
SSD annotation::

    <ssd:Component name="plant" source="resources/StewartPlatformNativeME.fmu">
      ...
      <ssd:Annotations>
        <ssc:Annotation type="org.stewart-cosim">
          <sc:ModelExchange xmlns:sc="urn:stewart-cosim:ssp:1" solver="fixed-step" substeps="1"/>
        </ssc:Annotation>
      </ssd:Annotations>
    </ssd:Component>

or by the master's option ``Simulation(..., model_exchange={"plant": {"solver": "cvode"}})``
(``stewart-cosim run --model-exchange plant:solver=cvode``), whose settings override the
annotation's.
"""
from __future__ import annotations

import ctypes
import dataclasses
import math
from ctypes import POINTER, byref, c_double
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Optional

import numpy as np

from cosim.errors import CosimError, FMICallError
from cosim.fmi.fmi2 import INSTANTIATED, STEPPING, FMUInstance, _callbacks, _ENV_IDS, _ROUTES

__all__ = ["ModelExchangeSettings", "ModelExchangeInstance", "SOLVERS", "component_settings",
           "settings_from_annotation", "parse_settings"]

SOLVERS = ("fixed-step", "cvode")
#: element of the org.stewart-cosim component annotation that asks for model exchange
ANNOTATION_ELEMENT = "ModelExchange"


@dataclass(frozen=True)
class ModelExchangeSettings:
    """How the master integrates one model-exchange component.

    Parameters
    ----------
    solver : {"fixed-step", "cvode"}
        Fourth-order Runge-Kutta with ``substeps`` equal steps per communication step,
        or CVODE (BDF) through :mod:`fmpy.sundials`.
    substeps : int
        Runge-Kutta steps per communication step (fixed-step), >= 1.
    rtol : float
        CVODE's relative tolerance (absolute: ``rtol`` times each state's nominal).
    event_tolerance : float
        Width [s] to which a state event is bracketed by bisection (fixed-step).
    max_events : int
        Events allowed in one communication step before the run is refused as chattering.
    max_event_iterations : int
        ``fmi2NewDiscreteStates`` calls allowed at one event.
    """

    solver: str = "fixed-step"
    substeps: int = 1
    rtol: float = 1e-8
    event_tolerance: float = 1e-10
    max_events: int = 1000
    max_event_iterations: int = 100

    def __post_init__(self):
        if self.solver not in SOLVERS:
            raise ValueError(f"solver {self.solver!r} is not one of {SOLVERS}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"substeps = {self.substeps!r}: must be an integer >= 1")
        for name in ("rtol", "event_tolerance"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{name} = {v!r}: must be a positive number")
        for name in ("max_events", "max_event_iterations"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ValueError(f"{name} = {getattr(self, name)!r}: must be an integer >= 1")


_FIELDS = {f.name: f.type for f in dataclasses.fields(ModelExchangeSettings)}


def parse_settings(values: Mapping[str, Any], where: str, base: Optional[ModelExchangeSettings] = None
                   ) -> ModelExchangeSettings:
    """Settings from ``{"solver": ..., "substeps": ...}`` (strings converted) over ``base``.

    Raises
    ------
    ValueError
        Naming ``where``, an unknown key or a bad value.
    """
    base = base or ModelExchangeSettings()
    changes = {}
    for key, value in dict(values).items():
        k = str(key).replace("-", "_")
        if k not in _FIELDS:
            raise ValueError(f"{where}: unknown model-exchange setting {key!r}; known: {', '.join(_FIELDS)}")
        try:
            if k == "solver":
                value = str(value).strip().lower().replace("_", "-")
            elif k in ("substeps", "max_events", "max_event_iterations"):
                if isinstance(value, float) and not value.is_integer():
                    raise ValueError
                value = int(value)
            else:
                value = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: model-exchange setting {key} = {value!r} is not a valid "
                             f"{'integer' if k in ('substeps', 'max_events', 'max_event_iterations') else 'number'}"
                             ) from None
        changes[k] = value
    try:
        return dataclasses.replace(base, **changes)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


def settings_from_annotation(component) -> Optional[ModelExchangeSettings]:
    """The settings of a component's ``org.stewart-cosim`` ``ModelExchange`` annotation, or None."""
    from cosim.errors import SSPError
    from cosim.ssp import COSIM_ANNOTATION_TYPE, COSIM_NS

    for a in component.annotations:
        if a.type != COSIM_ANNOTATION_TYPE or not a.xml:
            continue
        el = a.element()
        if el.tag != f"{{{COSIM_NS}}}{ANNOTATION_ELEMENT}":
            raise SSPError(f"component {component.name!r}: annotation {COSIM_ANNOTATION_TYPE} of a component must "
                           f"hold a {ANNOTATION_ELEMENT} element in namespace {COSIM_NS}", element="ssc:Annotation")
        try:
            return parse_settings(dict(el.attrib), f"component {component.name!r} (SSD annotation)")
        except ValueError as e:
            raise SSPError(str(e), element="ssc:Annotation") from None
    return None


def component_settings(component, model_description, option=None) -> Optional[ModelExchangeSettings]:
    """Whether (and how) a component runs as model exchange; None: co-simulation.

    Parameters
    ----------
    component : cosim.ssp.Component
    model_description : fmpy model description
    option : dict, bool or None
        The master's ``model_exchange[component]``: settings (override the annotation's),
        True (the annotation's or the defaults), False (co-simulation even if the
        annotation asks), None (the annotation decides, else the component's SSP
        ``implementation``: ``"ModelExchange"`` asks for model exchange,
        ``"CoSimulation"`` for co-simulation, ``"any"`` lets the FMU's kinds decide).

    Raises
    ------
    CosimError
        Model exchange asked for an FMU without it; bad settings.
    """
    md = model_description
    try:
        ann = settings_from_annotation(component)
        if option is False:
            asked, settings = False, None
        elif option is None:
            implementation = getattr(component, "implementation", "any")
            asked, settings = ann is not None or implementation == "ModelExchange", ann
            if implementation == "CoSimulation" and ann is None:
                option = False  # the SSD asks for co-simulation: refused below for an ME-only FMU
        elif option is True:
            asked, settings = True, ann or ModelExchangeSettings()
        elif isinstance(option, Mapping):
            asked, settings = True, parse_settings(option, f"component {component.name!r} (model_exchange option)",
                                                   ann)
        else:
            raise ValueError(f"component {component.name!r}: model_exchange option {option!r} must be a dict of "
                             "settings, True or False")
    except ValueError as e:
        raise CosimError(str(e)) from None
    if md.modelExchange is None:
        if asked:
            by = ("the model_exchange option" if option is not None else
                  "its SSD annotation" if ann is not None else "its SSD implementation=\"ModelExchange\"")
            raise CosimError(f"component {component.name!r}: model exchange was asked for ({by}), but "
                             f"{component.source} offers co-simulation only; drop the request or use an FMU with "
                             "a ModelExchange interface")
        return None
    if md.coSimulation is None:
        if option is False:
            raise CosimError(f"component {component.name!r}: co-simulation was asked for (model_exchange option "
                             f"False, or its SSD implementation=\"CoSimulation\"), but {component.source} offers "
                             "model exchange only")
        return settings or ModelExchangeSettings()
    return (settings or ModelExchangeSettings()) if asked else None


class _Refused(Exception):
    """Internal: the adapter ends a call with an FMI status and a message."""

    def __init__(self, function: str, status: int, message: str):
        super().__init__(message)
        self.function, self.status, self.message = function, status, message


class _NoInput:
    """The input object fmpy's CVodeSolver calls (inputs are held by the FMU itself here)."""

    @staticmethod
    def apply(t):
        return None


class ModelExchangeInstance(FMUInstance):
    """An FMI 2.0 model-exchange FMU that the master steps like a co-simulation one.

    Parameters
    ----------
    name, model_description, unzipdir, log_capacity
        As :class:`~cosim.fmi.fmi2.FMUInstance`.
    settings : ModelExchangeSettings
        Solver and event settings.

    Attributes
    ----------
    native_pointers : bool
        False: ``functions["fmi2DoStep"]`` (and the value setters) are Python callables,
        not the FMU's C functions.
    events : list of (float, str)
        Every event handled since initialization: its time [s] and its kind (``"time"``,
        ``"state"``, ``"step"``, ``"input"``, ``"initial"``).
    """

    native_pointers = False
    kind = "model-exchange"

    def __init__(self, name: str, model_description, unzipdir: str, log_capacity: int = 500,
                 settings: Optional[ModelExchangeSettings] = None):
        super().__init__(name, model_description, unzipdir, log_capacity)
        self.settings = settings or ModelExchangeSettings()
        md = model_description
        self.nx = len(md.derivatives)
        self.nz = int(md.numberOfEventIndicators or 0)
        self.events = []
        self._raw: Dict[str, Any] = {}
        self._time = 0.0
        self._event_mode = False
        self._next_event: Optional[float] = None
        self._inputs_set = False
        self._solver = None
        self._solver_stale = True
        self._x = np.zeros(self.nx)
        self._dx = np.zeros(self.nx)
        self._z = np.zeros(self.nz)
        self._z_buf = np.zeros(self.nz)
        self._px = self._x.ctypes.data_as(POINTER(c_double))
        self._pdx = self._dx.ctypes.data_as(POINTER(c_double))
        self._pz = self._z_buf.ctypes.data_as(POINTER(c_double))
        self._step_events = not bool(md.modelExchange.completedIntegratorStepNotNeeded)

    def __repr__(self) -> str:
        return f"ModelExchangeInstance({self.name!r}, state={self.state!r}, solver={self.settings.solver!r})"

    # ------------------------------------------------------------------ messages
    def _say(self, status: int, text: str) -> None:
        """A line of the adapter's own in the instance's log (and the logger)."""
        self._on_log(self.name.encode(), status, b"cosim.fmi.fmi2_me", text.encode("utf-8", "replace"))

    def _refuse(self, function: str, text: str, status: int = 3):
        raise _Refused(function, status, f"{self.name}: {text}")

    def fmi_name(self, function: str) -> str:
        """The adapter's own functions (its doStep is the master's integration) keep their names."""
        return function

    def asks_to_terminate(self) -> bool:
        """The FMU asked to end the simulation (terminateSimulation) in the last doStep."""
        return getattr(self, "_terminate_request", None) is not None

    def last_successful_time(self) -> Optional[float]:
        """None: a model-exchange run that the FMU ends stops at the last communication point."""
        return None

    # ------------------------------------------------------------------ lifecycle
    def instantiate(self) -> None:
        """Load the library (FMPy's ``FMU2Model``) and ``fmi2Instantiate`` as model exchange."""
        from fmpy.fmi2 import FMU2Model, fmi2ModelExchange
        import pathlib

        md = self.model_description
        self._env_id = next(_ENV_IDS)
        _ROUTES[self._env_id] = self
        self._callbacks = _callbacks(self._env_id)
        try:
            self._fmu = FMU2Model(guid=md.guid, unzipDirectory=self.unzipdir,
                                  modelIdentifier=md.modelExchange.modelIdentifier, instanceName=self.name)
        except Exception as e:
            raise CosimError(f"component {self.name!r}: cannot load the FMU's shared library: {e}") from e
        raw = self._fmu._functions
        resources = pathlib.Path(self.unzipdir, "resources").as_uri()
        handle = raw["fmi2Instantiate"](self.name.encode("utf-8"), fmi2ModelExchange, md.guid.encode("utf-8"),
                                        resources.encode("utf-8"), byref(self._callbacks), 0, 1)
        if not handle:
            self._fmu.freeLibrary()
            self._fmu = None
            raise FMICallError(self.name, "fmi2Instantiate", 3, None, self.log_lines())
        self.component = ctypes.c_void_p(handle)
        self._fmu.component = handle
        self._install(raw)
        self.lifecycle.append("fmi2Instantiate")
        self.state = INSTANTIATED

    def _install(self, raw: Dict[str, Any]) -> None:
        """``raw``: the FMU's functions with FMI 2.0 names and signatures; ``functions``: what the master calls."""
        self._raw = raw
        self.functions = dict(raw)
        self.functions.update({
            "fmi2DoStep": self._do_step,
            "fmi2SetReal": self._set_real,
            "fmi2SetInteger": self._discrete_setter("fmi2SetInteger"),
            "fmi2SetBoolean": self._discrete_setter("fmi2SetBoolean"),
            "fmi2GetReal": raw["fmi2GetReal"],
            "fmi2GetInteger": raw["fmi2GetInteger"],
            "fmi2GetBoolean": raw["fmi2GetBoolean"],
            "fmi2ExitInitializationMode": self._exit_initialization,
            "fmi2Reset": self._reset,
        })

    def setup_experiment(self, start_time: float, stop_time: Optional[float] = None,
                         tolerance: Optional[float] = None) -> None:
        """``fmi2SetupExperiment``; the adapter's time starts there. The tolerance given is the
        co-simulation one and not used: the master's integrator has its own (``rtol``)."""
        tol = self.settings.rtol if self.settings.solver == "cvode" else 0.0
        self.call("fmi2SetupExperiment", 1 if self.settings.solver == "cvode" else 0, tol, float(start_time),
                  0 if stop_time is None else 1, 0.0 if stop_time is None else float(stop_time), time=start_time)
        self._time = float(start_time)

    # the FMI-shaped functions the master calls ------------------------------------------
    def _guard(self, function: str, body, *args) -> int:
        try:
            return body(*args)
        except _Refused as r:
            self._say(r.status, f"{r.function}: {r.message}" if r.function != function else r.message)
            return r.status

    def _exit_initialization(self, component) -> int:
        def body():
            s = self._raw["fmi2ExitInitializationMode"](component)
            if s > 1:
                return s
            self._event_mode = True  # FMI 2.0: exit initialization mode enters event mode
            self.events = []
            self._event_iteration(self._time, "initial")
            self._read_states()
            self._z[:] = self._indicators(self._time)
            self._inputs_set = False
            self._solver = None
            return s
        return self._guard("fmi2ExitInitializationMode", body)

    def _reset(self, component) -> int:
        s = self._raw["fmi2Reset"](component)
        self._solver, self._event_mode, self._next_event, self.events = None, False, None, []
        return s

    def _set_real(self, component, vr, n, values) -> int:
        s = self._raw["fmi2SetReal"](component, vr, n, values)
        if self.state == STEPPING:
            self._inputs_set = True
        return s

    def _discrete_setter(self, function: str):
        raw = self._raw[function]

        def set_discrete(component, vr, n, values) -> int:
            if self.state != STEPPING:
                return raw(component, vr, n, values)

            def body():
                self._call_raw("fmi2EnterEventMode")
                self._event_mode = True
                s = raw(component, vr, n, values)
                if s > 1:
                    return s
                self._event_iteration(self._time, "input")
                self._read_states()
                self._z[:] = self._indicators(self._time)
                self._solver_stale = True
                return s
            return self._guard(function, body)
        return set_discrete

    def _do_step(self, component, t, h, no_set_prior) -> int:
        return self._guard("fmi2DoStep", self._step, float(t), float(h))

    # ------------------------------------------------------------------ FMI calls
    def _call_raw(self, function: str, *args) -> int:
        s = self._raw[function](self.component, *args)
        if s > 1:
            self._refuse(function, f"{function} returned {('discard', 'error', 'fatal')[min(s, 4) - 2]} at t = "
                                   f"{self._time!r} s", s)
        return s

    def _set_time(self, t: float) -> None:
        self._call_raw("fmi2SetTime", c_double(t))

    def _read_states(self) -> None:
        if self.nx:
            self._call_raw("fmi2GetContinuousStates", self._px, self.nx)

    def _set_states(self, x: np.ndarray) -> None:
        if self.nx:
            self._call_raw("fmi2SetContinuousStates", x.ctypes.data_as(POINTER(c_double)), self.nx)

    def _derivatives(self, t: float, x: np.ndarray) -> np.ndarray:
        self._set_time(t)
        self._set_states(x)
        s = self._raw["fmi2GetDerivatives"](self.component, self._pdx, self.nx)
        if s == 2:
            self._refuse("fmi2GetDerivatives", f"fmi2GetDerivatives returned fmi2Discard at t = {t!r} s: the FMU asks "
                         "the integrator to retry with a smaller step, which this master's model-exchange solvers do "
                         "not do (feature not supported); see the FMU's message above", 2)
        if s > 2:
            self._refuse("fmi2GetDerivatives", f"fmi2GetDerivatives failed at t = {t!r} s", s)
        return self._dx.copy()

    def _indicators(self, t: float) -> np.ndarray:
        if not self.nz:
            return self._z_buf
        s = self._raw["fmi2GetEventIndicators"](self.component, self._pz, self.nz)
        if s == 2:
            self._refuse("fmi2GetEventIndicators", f"fmi2GetEventIndicators returned fmi2Discard at t = {t!r} s (the "
                         "FMU asks for a smaller step; not supported)", 2)
        if s > 2:
            self._refuse("fmi2GetEventIndicators", f"fmi2GetEventIndicators failed at t = {t!r} s", s)
        return self._z_buf.copy()

    # ------------------------------------------------------------------ events
    def _event_iteration(self, t: float, kind: str) -> None:
        """In event mode at time t: iterate fmi2NewDiscreteStates, then continuous-time mode."""
        for _ in range(self.settings.max_event_iterations):
            info = self._new_discrete_states()
            if info.terminateSimulation:
                self._terminate_request = t
                self._refuse("fmi2NewDiscreteStates",
                             f"the FMU asked to terminate the simulation (terminateSimulation) at the {kind} event "
                             f"at t = {t!r} s: the run ends at the last communication point", status=2)
            if not info.newDiscreteStatesNeeded:
                break
        else:
            self._refuse("fmi2NewDiscreteStates",
                         f"the event iteration at t = {t!r} s did not settle: newDiscreteStatesNeeded after "
                         f"{self.settings.max_event_iterations} calls of fmi2NewDiscreteStates "
                         "(raise max_event_iterations if the model needs more)")
        self._call_raw("fmi2EnterContinuousTimeMode")
        self._event_mode = False
        self._next_event = float(info.nextEventTime) if info.nextEventTimeDefined else None
        if self._next_event is not None and self._next_event < t - 1e-12 * max(1.0, abs(t)):
            self._refuse("fmi2NewDiscreteStates", f"the FMU's next time event {self._next_event!r} s is before the "
                                                  f"current time {t!r} s")
        if info.valuesOfContinuousStatesChanged or info.nominalsOfContinuousStatesChanged:
            self._solver_stale = True  # CVODE restarts, with the new nominals
        self.events.append((t, kind))

    def _new_discrete_states(self):
        """One ``fmi2NewDiscreteStates``: its event info (newDiscreteStatesNeeded, terminateSimulation,
        valuesOfContinuousStatesChanged, nominalsOfContinuousStatesChanged, nextEventTimeDefined,
        nextEventTime)."""
        from fmpy.fmi2 import fmi2EventInfo

        info = fmi2EventInfo()
        self._call_raw("fmi2NewDiscreteStates", byref(info))
        return info

    def _completed_integrator_step(self):
        """``fmi2CompletedIntegratorStep``: (enterEventMode, terminateSimulation)."""
        enter, terminate = ctypes.c_int(0), ctypes.c_int(0)
        self._call_raw("fmi2CompletedIntegratorStep", 1, byref(enter), byref(terminate))
        return bool(enter.value), bool(terminate.value)

    def _handle_event(self, t: float, x: np.ndarray, kind: str, events_in_step: int) -> np.ndarray:
        if events_in_step >= self.settings.max_events:
            self._refuse("fmi2DoStep", f"more than {self.settings.max_events} events in the communication step "
                                       f"ending after t = {t!r} s (chattering, or events accumulating: a Zeno "
                                       "model?); not supported: raise max_events if the model really needs them")
        self._set_time(t)
        self._set_states(x)
        self._call_raw("fmi2EnterEventMode")
        self._event_mode = True
        self._event_iteration(t, kind)
        self._read_states()
        return self._x.copy()

    @staticmethod
    def _crossed(z0: np.ndarray, z1: np.ndarray) -> bool:
        return bool(np.any((z0 > 0) != (z1 > 0)))

    # ------------------------------------------------------------------ the step
    def _step(self, t: float, h: float) -> int:
        scale = max(abs(self._time), h)
        if not (h > 0 and math.isfinite(h)):
            self._refuse("fmi2DoStep", f"fmi2DoStep at t = {t!r} s: communicationStepSize = {h!r}; it must be a "
                                       "positive number")
        if not abs(t - self._time) <= 1e-9 * scale:
            self._refuse("fmi2DoStep", f"fmi2DoStep: currentCommunicationPoint = {t!r} s, but the component is at "
                                       f"t = {self._time!r} s")
        events = 0
        x = self._x.copy()
        if self._inputs_set:  # inputs set at t: an indicator they move across its zero is an event at t
            self._inputs_set = False
            self._solver_stale = True
            if self.nz:
                z = self._indicators(t)
                if self._crossed(self._z, z):
                    x = self._handle_event(t, x, "input", events)
                    events += 1
                self._z[:] = self._indicators(t)
        if self.settings.solver == "fixed-step":
            x = self._step_rk4(t, h, x, events)
        else:
            x = self._step_cvode(t, h, x, events)
        self._x[:] = x
        self._time = t + h
        return 0

    def _rk4(self, t: float, x: np.ndarray, dt: float) -> np.ndarray:
        """One classical RK4 step (the arithmetic of plant_core_step, fmus/native/plant_core.c)."""
        hd, c = 0.5 * dt, dt / 6.0
        k1 = self._derivatives(t, x)
        k2 = self._derivatives(t + hd, x + hd * k1)
        k3 = self._derivatives(t + hd, x + hd * k2)
        k4 = self._derivatives(t + dt, x + dt * k3)
        return x + c * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def _at(self, t: float, x: np.ndarray) -> np.ndarray:
        """Put the FMU at (t, x); its event indicators there."""
        self._set_time(t)
        self._set_states(x)
        return self._indicators(t)

    def _step_rk4(self, t: float, h: float, x: np.ndarray, events: int) -> np.ndarray:
        n = self.settings.substeps
        dt = h / n
        s = 0.0
        tol = self.settings.event_tolerance
        for _ in range(n):
            # the substep [t + s, t + s + dt] as plant_core_step takes it; cut at events
            s_end = s + dt
            t_cur, t_end = t + s, t + s_end
            while True:
                if self._time_event_due(t_cur):  # due now (at a communication point a step ended a hair before)
                    x = self._handle_event(t_cur, x, "time", events)
                    events += 1
                    self._z[:] = self._at(t_cur, x)
                timed, t_target = self._time_event_before(t_cur, t_end)
                if t_cur == t + s and t_target == t_end:  # a whole substep
                    x_new = self._rk4_substep(t, s, dt, x)
                else:
                    x_new = self._rk4(t_cur, x, t_target - t_cur)
                z_new = self._at(t_target, x_new)
                if self.nz and self._crossed(self._z, z_new):
                    lo, hi, x_hi = t_cur, t_target, x_new
                    while hi - lo > tol:
                        mid = lo + 0.5 * (hi - lo)
                        if mid <= lo or mid >= hi:
                            break
                        x_mid = self._rk4(t_cur, x, mid - t_cur)
                        z_mid = self._at(mid, x_mid)
                        if self._crossed(self._z, z_mid):
                            hi, x_hi = mid, x_mid
                        else:
                            lo = mid
                    x = self._handle_event(hi, x_hi, "state", events)
                    events += 1
                    t_cur = hi
                    self._z[:] = self._at(t_cur, x)
                    continue
                x, t_cur = x_new, t_target
                self._z[:] = z_new
                if self._step_events:
                    enter, terminate = self._completed_integrator_step()
                    if terminate:
                        self._terminate_request = t_cur
                        self._refuse("fmi2CompletedIntegratorStep",
                                     f"the FMU asked to terminate the simulation (terminateSimulation) at t = "
                                     f"{t_cur!r} s: the run ends at the last communication point", status=2)
                    if enter:
                        x = self._handle_event(t_cur, x, "step", events)
                        events += 1
                        self._z[:] = self._at(t_cur, x)
                if timed:  # the piece ended at the time event
                    x = self._handle_event(t_cur, x, "time", events)
                    events += 1
                    self._z[:] = self._at(t_cur, x)
                if t_cur >= t_end:
                    break
            s = s_end
        return x

    def _eps(self, t: float) -> float:
        """Times closer than this are one instant (a few units of roundoff of t)."""
        return 4e-16 * max(1.0, abs(t))

    def _time_event_due(self, t: float) -> bool:
        return self._next_event is not None and self._next_event <= t + self._eps(t)

    def _time_event_before(self, t: float, t_end: float):
        """(a time event ends this piece, where the piece ends): at the event, or at t_end for an
        event within roundoff of t_end (handled there)."""
        nxt = self._next_event
        if nxt is None or nxt > t_end + self._eps(t_end):
            return False, t_end
        return True, (nxt if nxt < t_end - self._eps(t_end) else t_end)

    def _rk4_substep(self, t: float, s: float, dt: float, x: np.ndarray) -> np.ndarray:
        """A whole substep: the base times t + s, t + (s + dt/2), t + (s + dt), as plant_core_step has them."""
        hd, c = 0.5 * dt, dt / 6.0
        k1 = self._derivatives(t + s, x)
        k2 = self._derivatives(t + (s + 0.5 * dt), x + hd * k1)
        k3 = self._derivatives(t + (s + 0.5 * dt), x + hd * k2)
        k4 = self._derivatives(t + (s + dt), x + dt * k3)
        return x + c * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    # ------------------------------------------------------------------ CVODE
    def _cvode(self, t: float):
        try:
            from fmpy.sundials import CVodeSolver
        except Exception as e:  # the SUNDIALS libraries fmpy ships do not load here
            self._refuse("fmi2DoStep", f"solver 'cvode' needs fmpy.sundials, which does not load on this machine "
                                       f"({e}); use solver='fixed-step'")
        raw, comp = self._raw, self.component
        err = []

        def checked(function, *args):
            s = raw[function](comp, *args)
            if s > 1 and not err:
                err.append((function, s))
            return s

        self._cv_err = err
        return CVodeSolver(
            nx=self.nx, nz=self.nz,
            get_x=lambda px, nx: checked("fmi2GetContinuousStates", px, nx),
            set_x=lambda px, nx: checked("fmi2SetContinuousStates", px, nx),
            get_dx=lambda px, nx: checked("fmi2GetDerivatives", px, nx),
            get_z=lambda pz, nz: checked("fmi2GetEventIndicators", pz, nz),
            get_nominals=lambda px, nx: checked("fmi2GetNominalsOfContinuousStates", px, nx),
            set_time=lambda tt: checked("fmi2SetTime", c_double(tt)),
            input=_NoInput(), startTime=t, relativeTolerance=self.settings.rtol, maxNumSteps=100000)

    def _check_cvode(self, t: float) -> None:
        if self._cv_err:
            function, s = self._cv_err[0]
            self._cv_err.clear()
            if function in ("fmi2GetDerivatives", "fmi2GetEventIndicators") and s == 2:
                self._refuse(function, f"{function} returned fmi2Discard near t = {t!r} s (the FMU asks for a "
                                       "smaller step; CVODE is not told: not supported)", 2)
            self._refuse(function, f"{function} failed near t = {t!r} s", s)

    def _step_cvode(self, t: float, h: float, x: np.ndarray, events: int) -> np.ndarray:
        self._set_time(t)
        self._set_states(x)
        if self._solver is None:
            self._solver = self._cvode(t)
            self._solver_stale = False
        elif self._solver_stale:
            self._solver.reset(t)
            self._solver_stale = False
        t_end = t + h
        t_cur = t
        while t_cur < t_end:
            if self._time_event_due(t_cur):
                x = self._handle_event(t_cur, x, "time", events)
                events += 1
                self._solver.reset(t_cur)
            timed, t_next = self._time_event_before(t_cur, t_end)
            try:
                root, _, t_ret = self._solver.step(t_cur, t_next)
            except RuntimeError as e:
                self._check_cvode(t_cur)
                self._refuse("fmi2DoStep", f"CVODE failed in the step from t = {t_cur!r} s: {e}")
            self._check_cvode(t_cur)
            t_cur = t_ret
            self._set_time(t_cur)
            self._read_states()
            x = self._x.copy()
            self._set_states(x)
            handled = False
            if self._step_events:
                enter, terminate = self._completed_integrator_step()
                if terminate:
                    self._terminate_request = t_cur
                    self._refuse("fmi2CompletedIntegratorStep", f"the FMU asked to terminate the simulation "
                                 f"(terminateSimulation) at t = {t_cur!r} s: the run ends at the last communication "
                                 "point", status=2)
                if enter:
                    x = self._handle_event(t_cur, x, "step", events)
                    events, handled = events + 1, True
            if root:
                x = self._handle_event(t_cur, x, "state", events)
                events, handled = events + 1, True
            elif timed and t_cur >= t_next:
                x = self._handle_event(t_cur, x, "time", events)
                events, handled = events + 1, True
            if handled:
                self._solver.reset(t_cur)
            if t_cur >= t_end:
                break
        self._set_time(t_end)
        self._set_states(x)
        self._z[:] = self._indicators(t_end)
        return x
