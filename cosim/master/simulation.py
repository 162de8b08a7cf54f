"""The fixed-step co-simulation master: an SSP system of FMI 2.0 and FMI 3.0 co-simulation (and FMI 2.0
model-exchange) FMUs over FMPy.

FMI 3.0 components run through an adapter that presents them as FMI 2.0 ones
(:mod:`cosim.fmi.fmi3`, chosen in :mod:`cosim.fmi.components`).

Lifecycle (:class:`Simulation`), in the manner of libcosim's
``setup() -> initialize() -> do_step()``:

1. **Set-up** (constructor): read the SSP, extract each FMU once, read the model
   descriptions, check every connection (causality, type, unit, one source per
   input), resolve the parameter values (SSD bindings, run-time parameter sets,
   start values), derive the stepping order. Nothing is instantiated yet.
2. **Initialization** (:meth:`Simulation.initialize`, done on first use):
   ``fmi2Instantiate``; start values and parameters set with their FMI types;
   ``fmi2SetupExperiment``; ``fmi2EnterInitializationMode``; the initial exchange
   (outputs to inputs, in data-flow order, repeated until nothing changes, so
   values propagate through chains whose outputs depend on inputs in
   initialization mode); ``fmi2ExitInitializationMode``; the values at t_0 go to
   the observers.
3. **Stepping** (:meth:`Simulation.advance`, :meth:`Simulation.step_until`): the
   fixed-step loop, Gauss-Seidel or Jacobi (:mod:`cosim.master.stepping`; the bus and the
   ports it runs over are :mod:`cosim.master.wiring`'s). Algebraic loops
   (:mod:`cosim.master.loops`) are solved by iteration after every step.
4. **End** (:meth:`Simulation.close`): ``fmi2Terminate`` and ``fmi2FreeInstance``
   for every instance; on an error only the calls the FMI 2.0 standard allows
   (after fmi2Discard terminate, after fmi2Error or fmi2Fatal only free).

Time is an integer step count: t_k is the exact rational t_0 + k h (t_0 and h
taken as the decimals they are written as) rounded once to a double, never an
accumulated sum, so 20000 steps of 0.5 ms end at exactly 10.0 and three steps of
0.1 s at exactly 0.3.

Schemes
-------
``"jacobi"``
    Every FMU gets its inputs from the outputs at t_k, all step, then all
    outputs are read: inside a feedback loop each signal arrives one step late.
``"gauss-seidel"`` (default)
    The FMUs step one after the other in :attr:`Simulation.order`; an FMU that
    steps later sees the t_k+1 outputs of those that stepped before it, the
    others' at t_k. See :func:`cosim.master.coupling.stepping_order` for how the order
    is derived when the SSD or the caller does not give one.

The hot loop
------------
Every exchanged value lives in one float64 numpy array, the *bus*. Value
references are resolved once into ctypes arrays. Per FMU and step there is one
``fmi2SetReal`` (its inputs gathered from the bus with ``ndarray.take`` into a
preallocated buffer whose pointer goes to the FMU; when the sources of an FMU's
inputs occupy consecutive bus slots, which sorting the inputs by source makes the
common case, the pointer goes straight into the bus and nothing is copied), one
``fmi2DoStep`` and one ``fmi2GetReal`` writing straight into the FMU's slice of
the bus; the raw ctypes functions are called and their status checked in place. Integer and Boolean
connections go through a slower path with their own buffers. Observers
(:mod:`cosim.master.recording`) see the bus after each step.

The compiled kernel
-------------------
When every FMU's library exports its functions natively (every FMI 2.0 co-simulation
FMU that fmpy loads does), the same loop runs in C (:mod:`cosim.master.kernel`): the master
hands it the bus, the ports above (function pointers, instances, value references, the
connection map with its linear transformations, the stepping order) and calls it for
runs of up to 4096 steps; it returns early when a call fails (the error path is the
Python loop's: same component, function, status, step) and after every block of bus
rows the observers asked for (rows at the steps that are multiples of their
:attr:`~cosim.master.recording.Observer.step_stride`, handed over by
:meth:`~cosim.master.recording.Observer.steps_complete`). The arithmetic is the Python loop's,
so the results are the same bits; ``Simulation(kernel=False)`` or
``STEWART_COSIM_KERNEL=0`` keep the Python loop, which also runs when no C compiler is
found (:attr:`Simulation.kernel_refusal` says why).

Model exchange
--------------
FMI 2.0 model-exchange components are integrated by the master over each
communication step (:mod:`cosim.fmi.fmi2_me`): a component whose FMU offers model
exchange only always, one whose FMU offers both kinds only when asked (its SSD
annotation ``<sc:ModelExchange solver=... substeps=.../>``, or
``model_exchange={"plant": {...}}``, ``--model-exchange plant:solver=cvode``); otherwise
co-simulation. Such a component is a
:class:`~cosim.fmi.fmi2_me.ModelExchangeInstance`, an adapter with
:class:`~cosim.fmi.fmi2.FMUInstance`'s interface whose ``functions["fmi2DoStep"]``
integrates (RK4 substeps by default, or CVODE) with the inputs held as set at t_k and
time, state, step and input events handled as FMI 2.0 says; its
``native_pointers = False`` tells a compiled loop that its functions are Python. The
stepping loops above are the same for both kinds. FMI 3.0 model-exchange components are
a :class:`~cosim.fmi.fmi3_me.FMI3ModelExchangeInstance`: the same integration and
events over FMI 3.0's functions, the variables mapped as for FMI 3.0 co-simulation.
"""
from __future__ import annotations

import logging
import math
import os
import shutil
import sys
import tempfile
import weakref
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from cosim.master.coupling import (
    Endpoint, dataflow_order, resolve_connections, stepping_order, unconnected_inputs
)
from cosim.errors import close_matches
from cosim.errors import (ConnectionCheckError, CosimError, FMICallError, ParameterBindingError, SSPError,
                          UnknownVariableError)
from cosim.fmi.components import (create_instance, create_model_exchange_instance, master_view, refuse_out_of_process,
                                  why_not_carried)
from cosim.fmi.fmi2 import FATAL, STEPPING, FMUInstance, install_log_dispatcher
from cosim.fmi.fmi2_me import component_settings
from cosim.master.parameters import (assignments_from_mapping, assignments_from_sets, convert_value, resolve_values,
                                     start_value_problems)
from cosim.master.loops import (DEFAULT_LOOP_TOLERANCE, LOOP_MODES, AlgebraicLoopError, LoopSolver, LoopStatistics,
                                find_loops)
from cosim.master.recording import BusLayout, MemoryRecorder, Observer
from cosim.master.stepping import Stepping
from cosim.master.wiring import Wiring, _Failed
from cosim.ssp import FMU_MIME_TYPE, SSPPackage, SystemStructure, binding_assignments, load_parameter_sets, read_ssd

__all__ = ["Simulation", "simulate_ssp", "DEFAULT_STEP_SIZE", "SCHEMES"]

_log = logging.getLogger("cosim.master.simulation")

#: default communication step [s] (2 kHz)
DEFAULT_STEP_SIZE = 5e-4
SCHEMES = ("gauss-seidel", "jacobi")
#: steps per call of the compiled kernel at most (a KeyboardInterrupt waits for the call to end)
_SCHEME_ALIASES = {"gauss-seidel": "gauss-seidel", "gauss_seidel": "gauss-seidel", "gaussseidel": "gauss-seidel",
                   "gs": "gauss-seidel", "sequential": "gauss-seidel", "jacobi": "jacobi", "parallel": "jacobi"}


def _remove_workdir(workdir: str) -> None:
    """Delete the extracted FMUs and the ``sys.path`` entries pointing into them.

    pythonfmu inserts each instance's ``resources`` folder at the front of
    ``sys.path`` and never removes it; without this, every simulation would leave
    entries behind (pointing to deleted folders).
    """
    sys.path[:] = [p for p in sys.path if not str(p).startswith(workdir)]
    shutil.rmtree(workdir, ignore_errors=True)


def _decimal_fraction(x: float) -> Fraction:
    """The rational a float is written as (``0.1`` -> 1/10), for exact time arithmetic."""
    return Fraction(repr(float(x)))


def _normalize_scheme(scheme: str) -> str:
    s = _SCHEME_ALIASES.get(str(scheme).strip().lower())
    if s is None:
        raise ValueError(f"unknown scheme {scheme!r}; choose one of {SCHEMES}")
    return s


@dataclass(frozen=True)
class TerminationRequest:
    """An FMU's request to end the simulation: who, when, and the FMU's last log line."""

    component: str
    #: where the run ends [s]: the time the FMU reached inside the step (fmi2LastSuccessfulTime, FMI 3.0
    #: lastSuccessfulTime), when it says one later than the step's start, else the step's start
    time: float
    #: k of the step the FMU ended (the last communication point completed is t_k)
    step_index: int
    message: str = ""
    #: t_k, the start of that step [s] (``time`` when the FMU said no later time)
    step_start: Optional[float] = None

    def __str__(self) -> str:
        inside = self.step_start is not None and self.time != self.step_start
        return (f"component {self.component!r} asked to end the simulation at t = {self.time!r} s"
                + (f", reached inside the step from t = {self.step_start!r} s" if inside else "")
                + (f" ({self.message})" if self.message else ""))


class Simulation(Wiring, Stepping):
    """A co-simulation of an SSP system, set up once and stepped incrementally.

    Parameters
    ----------
    ssp : str or os.PathLike
        ``.ssp`` archive, unpacked SSP folder, or ``.ssd`` file.
    step_size : float, optional
        Communication step h [s]. Default: the SSD's ``org.stewart-cosim``
        annotation, else its OSP/OMSimulator step annotation, else 0.5 ms.
    scheme : {"gauss-seidel", "jacobi"}, optional
        Coupling scheme. Default: the SSD annotation, else Gauss-Seidel.
    order : sequence of str, optional
        Explicit Gauss-Seidel stepping order (every component once). Default: the
        SSD annotation, else derived from the connection graph
        (:func:`cosim.master.coupling.stepping_order`).
    start_time : float, optional
        t_0 [s]. Default: the SSD's ``DefaultExperiment/@startTime``, else 0.
    stop_time : float, optional
        End time of :meth:`run`; if given, also passed to ``fmi2SetupExperiment``
        as the stop time. Default: the SSD's ``DefaultExperiment/@stopTime`` (for
        :meth:`run` only), else 1 s.
    parameter_set : str, path, dict, ParameterSet or sequence, optional
        Run-time parameter set(s), applied after the SSD's own bindings: a set
        name (an ``.ssv`` of the package with that ``ParameterSet/@name``), an
        ``.ssv`` path, or ``{"component.variable": value}``.
    start_values : dict, optional
        ``{"component.variable": value}`` applied last; values are converted to
        the variable's type (strings are parsed, as from ``--set comp.var=value``).
    output : sequence of str, optional
        Variables the built-in in-memory recorder records (default: all outputs).
    recorders : sequence of Observer, optional
        Further observers (:class:`~cosim.master.recording.CSVRecorder`, ...).
    record : bool, optional
        Keep the built-in in-memory recorder (:attr:`result`). Default True.
    decimation : int, optional
        The in-memory recorder keeps every ``decimation``-th point. Default 1.
    strict : bool, optional
        Refuse unconnected inputs that have no value set, and SSD binding names
        that match no variable (which SSP says to ignore). Default False: both
        are reported in :attr:`warnings`.
    ssd_name : str, optional
        Which SSD of the package (default ``SystemStructure.ssd``).
    progress : bool, optional
        Show a tqdm progress bar on long runs.
    log_capacity : int, optional
        Log lines kept per FMU for error messages.
    kernel : bool, optional
        Step with the compiled kernel (:mod:`cosim.master.kernel`). Default (None): when it can
        be compiled or is compiled already, unless ``STEWART_COSIM_KERNEL=0``; False: the
        Python loop; True: the kernel or a :class:`~cosim.errors.CosimError` saying why
        not. The results are the same bits either way.
    out_of_process : sequence of str or dict, optional
        Components whose FMU runs in a child process of its own (:mod:`cosim.fmi.proxy`),
        as names, or ``{name: timeout}`` with the seconds to wait for any answer
        (default 60). A crash or ``exit()`` of such an FMU, or no answer in time,
        ends the run with :class:`~cosim.errors.FMICallError` (fmi2Fatal) naming the
        component and the time, instead of ending the master's process. Needs a C
        compiler (the proxy is compiled on first use into ``stewart-build/.proxy``). Default:
        the SSD's ``sc:OutOfProcess`` annotation elements (:mod:`cosim.ssp`), else
        none; an empty list overrides the SSD.
    model_exchange : dict, optional
        ``{component: settings}``: run these components as FMI 2.0 model exchange, the
        master integrating them (:mod:`cosim.fmi.fmi2_me`); settings is a dict
        (``{"solver": "cvode", "substeps": 4, "rtol": 1e-8, ...}``, over the component's
        SSD annotation), True (the annotation's or the defaults) or False (co-simulation
        for an FMU that offers both, whatever the annotation says). Components whose FMU
        offers model exchange only are integrated in any case.
    tolerance : float, optional
        Passed to every co-simulation FMU's ``fmi2SetupExperiment`` (``toleranceDefined``);
        default: each FMU's ``DefaultExperiment`` tolerance if it states one (as fmpy does),
        else none. The step size, if not given, is the SSD's (annotations), else the
        smallest ``DefaultExperiment`` step of the co-simulation FMUs, else
        :data:`DEFAULT_STEP_SIZE` (:attr:`step_size_source` says which).
    algebraic_loops : {"iterate", "delay"}, optional
        What to do with the system's algebraic loops (rings of connections through outputs
        with direct feedthrough, :mod:`cosim.master.loops`): ``"iterate"`` (default)
        solves each at every communication point, and in initialization mode, by
        fixed-point iteration with a Newton fallback; ``"delay"`` leaves them broken by
        the stepping order (each value one step late), as the master did before 0.3.
        The compiled kernel does not iterate: a system with a loop to iterate steps in Python.
    loop_tolerance : float, optional
        Relative tolerance of a loop's residual (default 1e-10).

    Attributes
    ----------
    structure : SystemStructure
        The SSD as read.
    order : list of str
        The stepping order (the calling order for Jacobi).
    init_order : list of str
        The order of the initial exchange (data flow, sources first).
    links : list of Link
        The checked connections, oriented source -> target.
    unconnected_inputs : list of str
        Every FMU input no connection feeds (``"component.variable"``); each
        keeps its start value (or the value set for it).
    warnings : list of str
        Unconnected inputs without a set value, ignored SSD binding names.
    model_exchange : dict
        ``{component: ModelExchangeSettings}`` of the components the master integrates.
    loops : list of AlgebraicLoop
        The algebraic loops between steps found (whatever ``algebraic_loops`` says).
    initial_loops : list of AlgebraicLoop
        Those of initialization mode (from the FMUs' ``InitialUnknowns``), solved after the
        initial exchange.
    loop_statistics : list of LoopStatistics
        Per loop solved by iteration: points, iterations, evaluations, Newton fallbacks,
        the largest accepted residual (reset by :meth:`reset`).

    Examples
    --------
    >>> with Simulation("stewart-build/stewart.ssp", parameter_set="passive") as sim:   # doctest: +SKIP
    ...     sim.step_until(1.0)
    ...     res = sim.result
    >>> res["time"][-1], res.dtype.names[:2]                                   # doctest: +SKIP
    (1.0, ('time', 'plant.payload.pose[1]'))
    """

    def __init__(self, ssp: Union[str, os.PathLike], *, step_size: Optional[float] = None,
                 scheme: Optional[str] = None, order: Optional[Sequence[str]] = None,
                 start_time: Optional[float] = None, stop_time: Optional[float] = None,
                 parameter_set=None, start_values: Optional[Mapping[str, Any]] = None,
                 output: Optional[Sequence[str]] = None, recorders: Sequence[Observer] = (),
                 record: bool = True, decimation: int = 1, strict: bool = False,
                 ssd_name: Optional[str] = None, progress: bool = False, log_capacity: int = 500,
                 kernel: Optional[bool] = None, out_of_process=None,
                 model_exchange: Optional[Mapping[str, Any]] = None, tolerance: Optional[float] = None,
                 algebraic_loops: str = "iterate", loop_tolerance: float = DEFAULT_LOOP_TOLERANCE):
        self._model_exchange_option = dict(model_exchange or {})
        self.package = SSPPackage(ssp)
        self.structure: SystemStructure = read_ssd(self.package, ssd_name)
        settings = self.structure.settings
        de = self.structure.default_experiment
        if tolerance is not None and not (tolerance > 0 and math.isfinite(tolerance)):
            raise ValueError(f"tolerance must be a positive number, not {tolerance!r}")
        self._tolerance_option = None if tolerance is None else float(tolerance)
        if algebraic_loops not in LOOP_MODES:
            raise ValueError(f"algebraic_loops must be one of {LOOP_MODES}, not {algebraic_loops!r}")
        if not (loop_tolerance > 0 and math.isfinite(loop_tolerance)):
            raise ValueError(f"loop_tolerance must be a positive number, not {loop_tolerance!r}")
        self.algebraic_loops_mode, self.loop_tolerance = algebraic_loops, float(loop_tolerance)
        self._loop_solvers: List[LoopSolver] = []
        self._init_loop_solvers: List[LoopSolver] = []
        if step_size is not None:
            self.step_size, self.step_size_source = float(step_size), "as given"
        elif settings.step_size is not None:
            self.step_size, self.step_size_source = float(settings.step_size), f"from the SSD ({settings.step_size_source})"
        else:  # provisional: the FMUs' default experiments decide once they are read (_setup)
            self.step_size, self.step_size_source = DEFAULT_STEP_SIZE, "the master's default"  # provisional
        if not (self.step_size > 0 and math.isfinite(self.step_size)):
            raise ValueError(f"step_size must be a positive number of seconds, not {self.step_size!r}")
        self.scheme = _normalize_scheme(scheme or settings.scheme or "gauss-seidel")
        self.start_time = float(start_time if start_time is not None else
                                (de.start_time if de is not None and de.start_time is not None else 0.0))
        self.stop_time = (float(stop_time) if stop_time is not None else
                          (de.stop_time if de is not None else None))
        # only a stop time the caller gave is promised to the FMUs (fmi2SetupExperiment): a
        # Simulation may be stepped past the SSD's DefaultExperiment
        self._fmu_stop_time = float(stop_time) if stop_time is not None else None
        self.strict = strict
        self.progress = progress
        self._log_capacity = log_capacity
        self._kernel_option = kernel
        self._plan = None
        self._kernel_decided = False
        #: why the stepping loop is the Python one (None while the compiled kernel is used or not yet decided)
        self.kernel_refusal: Optional[str] = None
        t0, h = _decimal_fraction(self.start_time), _decimal_fraction(self.step_size)
        self._den = math.lcm(t0.denominator, h.denominator)
        self._a = t0.numerator * (self._den // t0.denominator)
        self._b = h.numerator * (self._den // h.denominator)
        self._k = 0
        self._state = "created"
        #: set when an FMU asked to end the simulation (its doStep discarded with fmi2Terminated): the run
        #: ended there, cleanly, with every row up to that point, and one more at the time the FMU
        #: reached inside the step when it says one (fmi2LastSuccessfulTime)
        self.terminated_by: Optional[TerminationRequest] = None
        self._instances: List[FMUInstance] = []
        self._workdir = tempfile.mkdtemp(prefix="cosim-")
        self._finalizer = weakref.finalize(self, _remove_workdir, self._workdir)
        try:
            self._setup(order, settings, parameter_set, start_values)
            if self.step_size_source == "the master's default":
                self._step_from_fmus()
            self._setup_out_of_process(out_of_process if out_of_process is not None else settings.out_of_process,
                                       "out_of_process" if out_of_process is not None else
                                       f"the SSD's OutOfProcess annotation ({self.structure.origin})")
        except BaseException:
            self._finalizer()
            raise
        self._memory = MemoryRecorder(output, decimation) if record else None
        self._observers: List[Observer] = ([self._memory] if self._memory is not None else []) + list(recorders)
        try:
            self._build_layout()  # checks the recorded names now, before anything is instantiated
        except BaseException:
            self._finalizer()
            raise

    # ------------------------------------------------------------------ set-up
    def _step_from_fmus(self) -> None:
        """No step given and none in the SSD: the smallest step the co-simulation FMUs' default
        experiments state, else :data:`DEFAULT_STEP_SIZE`."""
        steps = {}
        for name, md in self.model_descriptions.items():
            de = getattr(md, "defaultExperiment", None)
            h = getattr(de, "stepSize", None) if de is not None else None
            if h is not None and name not in self.model_exchange:
                try:
                    h = float(h)
                except (TypeError, ValueError):
                    continue
                if h > 0 and math.isfinite(h):
                    steps[name] = h
        if not steps:
            return
        name = min(steps, key=steps.get)
        self.step_size = steps[name]
        self.step_size_source = (f"from the default experiment of {name!r}" if len(steps) == 1 else
                                 f"the smallest of the FMUs' default experiments ({name!r})")
        t0, h = _decimal_fraction(self.start_time), _decimal_fraction(self.step_size)
        self._den = math.lcm(t0.denominator, h.denominator)
        self._a = t0.numerator * (self._den // t0.denominator)
        self._b = h.numerator * (self._den // h.denominator)

    def tolerance_of(self, component: str) -> Optional[float]:
        """The tolerance passed to ``fmi2SetupExperiment`` of a component: the ``tolerance``
        given, else the FMU's ``DefaultExperiment`` tolerance (as fmpy passes it), else none."""
        if self._tolerance_option is not None:
            return self._tolerance_option
        de = getattr(self.model_descriptions[component], "defaultExperiment", None)
        tol = getattr(de, "tolerance", None) if de is not None else None
        try:
            tol = None if tol is None else float(tol)
        except (TypeError, ValueError):
            return None
        return tol if tol is not None and tol > 0 and math.isfinite(tol) else None

    def _setup(self, order, settings, parameter_set, start_values) -> None:
        system = self.structure.system
        if not system.components:
            raise SSPError("the system has no components", file=self.structure.origin)
        self.component_names = [c.name for c in system.components]
        self.model_descriptions: Dict[str, Any] = {}
        self._unzipdirs: Dict[str, str] = {}
        from fmpy import extract, read_model_description

        for comp in system.components:
            if comp.type != FMU_MIME_TYPE:
                raise SSPError(f"component {comp.name!r} has type {comp.type!r}; only FMUs ({FMU_MIME_TYPE}) "
                               "are supported", file=self.structure.origin, element="ssd:Component")
            if comp.source not in self._unzipdirs:
                fmu_path = self.package.local_path(comp.source, Path(self._workdir, "package"))
                unzipdir = Path(self._workdir, "fmu", f"{len(self._unzipdirs)}_{Path(comp.source).stem}")
                try:
                    extract(str(fmu_path), str(unzipdir))
                except Exception as e:
                    raise SSPError(f"component {comp.name!r}: {comp.source} is not a readable FMU: {e}",
                                   file=self.structure.origin) from e
                self._unzipdirs[comp.source] = str(unzipdir)
            try:
                md = read_model_description(self._unzipdirs[comp.source], validate=False)
            except Exception as e:
                raise CosimError(f"component {comp.name!r}: cannot read the model description of "
                                 f"{comp.source}: {e}") from e
            md = master_view(comp.name, comp.source, md)  # FMI 3.0 co-simulation: seen as FMI 2.0 (cosim.fmi.fmi3)
            if md.fmiVersion != "2.0" or (md.coSimulation is None and md.modelExchange is None):
                raise CosimError(f"component {comp.name!r}: {comp.source} is FMI {md.fmiVersion} "
                                 f"{'with' if md.coSimulation is not None else 'without'} co-simulation and "
                                 f"{'with' if md.modelExchange is not None else 'without'} model exchange; "
                                 "this master runs FMI 2.0 and FMI 3.0 co-simulation and model-exchange FMUs")
            bad_starts = start_value_problems(md)
            if bad_starts:
                raise CosimError(f"component {comp.name!r}: the model description of {comp.source} is invalid: "
                                 + "; ".join(bad_starts[:5]) + (f" (and {len(bad_starts) - 5} more)" if
                                                                len(bad_starts) > 5 else "")
                                 + ". Fix the FMU's export (FMPy's validation, `stewart-cosim validate FMU`, "
                                 "reports the same)")
            self.model_descriptions[comp.name] = md
        # which components the master integrates (FMI 2.0 model exchange), and how (cosim.fmi.fmi2_me)
        unknown = sorted(set(self._model_exchange_option) - set(self.component_names))
        if unknown:
            raise CosimError(f"model_exchange names no component of the system: {unknown}; components: "
                             f"{self.component_names}")
        self.model_exchange = {}
        for comp in system.components:
            me = component_settings(comp, self.model_descriptions[comp.name],
                                    self._model_exchange_option.get(comp.name))
            if me is not None:
                self.model_exchange[comp.name] = me

        self._connection_warnings: List[str] = []
        self.links, problems = resolve_connections(self.structure, self.model_descriptions, self._connection_warnings)
        if problems:
            raise ConnectionCheckError(problems)

        sets = load_parameter_sets(parameter_set, self.package)
        self._parameter_set_spec = parameter_set
        self._start_values = dict(start_values or {})
        self._resolve_values(sets)

        self.unconnected_inputs = unconnected_inputs(self.model_descriptions, self.links, self.component_names)
        self._check_unconnected()

        explicit = list(order) if order is not None else settings.order
        if explicit is not None:
            self._check_order(explicit, from_ssd=order is None)
            self.order = list(explicit)
        else:
            self.order = stepping_order(self.component_names, self.links)
        self.init_order = dataflow_order(self.component_names, self.links)
        self.loops = find_loops(self.order, self.model_descriptions, self.links)
        self.initial_loops = find_loops(self.init_order, self.model_descriptions, self.links, initial=True)

    def _setup_out_of_process(self, spec, what: str) -> None:
        """Folders that load the named components through the proxy (:mod:`cosim.fmi.proxy`)."""
        from cosim.fmi.proxy import build_proxy, normalize_out_of_process, prepare_out_of_process

        timeouts = normalize_out_of_process(spec, self.component_names, what)
        both = [c for c in timeouts if c in self.model_exchange]
        if both:
            raise CosimError(f"component {both[0]!r} is asked to run out of process and as model exchange; the "
                             "proxy carries co-simulation FMUs only: drop it from out_of_process or run it as "
                             "co-simulation")
        refuse_out_of_process(timeouts, self.model_descriptions)  # FMI 3.0 components: the proxy speaks FMI 2.0
        self.out_of_process = list(timeouts)
        self._instance_dirs = {}
        binaries = build_proxy() if timeouts else None
        for comp in self.structure.system.components:
            if comp.name in timeouts:
                md = self.model_descriptions[comp.name]
                self._instance_dirs[comp.name] = str(prepare_out_of_process(
                    comp.name, self._unzipdirs[comp.source], md.coSimulation.modelIdentifier,
                    Path(self._workdir, "proxy", comp.name), timeout=timeouts[comp.name], binaries=binaries))

    def _resolve_values(self, sets) -> None:
        assignments = (binding_assignments(self.structure)
                       + assignments_from_sets(sets, self.component_names)
                       + assignments_from_mapping(self._start_values, self.component_names))
        self._values, self._binding_warnings = resolve_values(self.structure, self.model_descriptions, assignments,
                                                              strict=self.strict)


    # ------------------------------------------------------------------ properties
    @property
    def step_index(self) -> int:
        """Index k of the current communication point t_k."""
        return self._k

    @property
    def time(self) -> float:
        """Current simulated time t_k = t_0 + k h [s] (exact, rounded once)."""
        return self.time_of(self._k)

    def time_of(self, k: int) -> float:
        """t_k for a step index k [s]."""
        return (self._a + k * self._b) / self._den

    @property
    def result(self) -> Optional[np.ndarray]:
        """What the built-in in-memory recorder holds (structured array), or None if ``record=False``."""
        return self._memory.result() if self._memory is not None else None

    @property
    def layout(self) -> BusLayout:
        """The bus layout (available after :meth:`initialize`)."""
        return self._layout

    @property
    def state(self) -> str:
        """``created``, ``initialized``, ``failed`` or ``closed``."""
        return self._state

    def add_observer(self, observer: Observer) -> None:
        """Attach an observer; after initialization it may only record what is on the bus."""
        self._observers.append(observer)
        if self._state == "initialized":
            observer.attach(self._layout)

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"Simulation({str(self.package.path)!r}, scheme={self.scheme!r}, step_size={self.step_size!r}, "
                f"order={self.order}, t={self.time!r}, state={self._state!r})")


    # ------------------------------------------------------------------ initialization
    def initialize(self) -> None:
        """Instantiate, set values, initialize with the initial exchange, record t_0.

        Called by :meth:`advance` / :meth:`step_until` on first use.

        Raises
        ------
        FMICallError
            If an FMU refuses a call (e.g. a parameter out of range in
            ``fmi2ExitInitializationMode``); every instance is then ended legally.
        """
        if self._state == "initialized":
            return
        if self._state in ("failed", "closed"):
            raise CosimError(f"the simulation is {self._state}; call reset() or create a new Simulation")
        self._initialize(reuse=False)

    def _initialize(self, reuse: bool) -> None:
        t0 = self.start_time
        self._k = 0
        try:
            if not reuse:
                self._instances = [create_instance(c.name, self.model_descriptions[c.name],
                                                   self._instance_dirs.get(c.name, self._unzipdirs[c.source]),
                                                   self._log_capacity, out_of_process=c.name in self._instance_dirs)
                                   if c.name not in self.model_exchange else
                                   create_model_exchange_instance(c.name, self.model_descriptions[c.name],
                                                                  self._unzipdirs[c.source], self._log_capacity,
                                                                  self.model_exchange[c.name])
                                   for c in self.structure.system.components]
                self._build_layout()
                for inst in self._instances:
                    inst.instantiate()
                self._build_ports()
                self._build_loop_solvers()
                self._plan, self._kernel_decided = None, False
                for o in self._observers:
                    o.attach(self._layout)
            else:
                self._bus[:] = 0.0
            self._apply_values()
            for inst, name in zip(self._instances, self.component_names):
                inst.setup_experiment(t0, self._fmu_stop_time, tolerance=self.tolerance_of(name))
            for inst in self._instances:
                inst.enter_initialization_mode(t0)
            self._initial_exchange()
            for s in self._init_loop_solvers:
                s.stats = LoopStatistics()
                s.solve(0)
            for inst in self._instances:
                inst.exit_initialization_mode(t0)
            for p in self._init_ports:
                self._fetch(p, 0)
            for s in self._loop_solvers:  # t_0 in step mode: the values the first step starts from agree
                s.stats = LoopStatistics()
                s.solve(0)
        except _Failed as f:
            inst = self._instances[f.index]
            inst.mark_failed(f.status)
            self._raise_failure(FMICallError(inst.name, inst.fmi_name(f.function), f.status, t0, inst.log_lines(),
                                             step_index=0))
        except (FMICallError, AlgebraicLoopError) as e:
            self._raise_failure(e)
        except BaseException:
            self._abort()
            raise
        self._state = "initialized"
        for o in self._observers:
            o.simulation_initialized(0, self.time_of(0), self._bus)
        self._step_hooks = [o.step_complete for o in self._observers
                            if type(o).step_complete is not Observer.step_complete]
        self._hook_observers = [o for o in self._observers if type(o).step_complete is not Observer.step_complete]

    def _apply_values(self) -> None:
        per_comp: Dict[str, List[Tuple[Any, Any]]] = {c: [] for c in self.component_names}
        for (comp, _), rv in self._values.items():
            if comp is not None:
                per_comp[comp].append((rv.variable, rv.value))
        for inst in self._instances:
            if per_comp[inst.name]:
                inst.set_values(per_comp[inst.name])
        # system input connectors: the value set for them, else the start value of what they feed
        for name, slot in self._system_slots.items():
            rv = self._values.get((None, name))
            if rv is not None:
                self._bus[slot] = float(rv.value)
                continue
            value = 0.0
            for l in self.links:
                if l.source.component is None and l.source.name == name and l.target.component is not None:
                    v = self._variable(l.target.component, l.target.name)
                    if v is not None and v.start is not None:
                        value = float(convert_value(v.start, v.type))
                        break
            self._bus[slot] = value


    def advance(self, n_steps: int, progress: Optional[bool] = None) -> float:
        """Take ``n_steps`` communication steps; returns the new time t_k [s].

        Parameters
        ----------
        n_steps : int
            Number of steps (0 is allowed).
        progress : bool, optional
            Show a progress bar (default: the constructor's ``progress``).

        Raises
        ------
        FMICallError
            An FMU call failed; ``.result`` holds what was recorded up to the last
            complete step, file recorders are flushed and closed, and every
            instance is ended legally.
        """
        n_steps = int(n_steps)
        if n_steps < 0:
            raise ValueError("n_steps must be >= 0")
        if self.terminated_by is not None:  # an FMU ended the run: nothing more to step
            return self.time
        self.initialize()
        install_log_dispatcher()
        for o in self._observers:
            o.reserve(n_steps)
        loop = self._loop_kernel if self._kernel_plan() is not None else \
            self._loop_gauss_seidel if self.scheme == "gauss-seidel" else self._loop_jacobi
        k0, k1 = self._k, self._k + n_steps
        show = self.progress if progress is None else progress
        try:
            if show and n_steps > 0:
                from tqdm.auto import tqdm

                chunk = max(1, min(2000, n_steps // 100 or 1))
                with tqdm(total=n_steps, unit="step", desc=f"t={self.time:.4g} s", leave=False) as bar:
                    for c0 in range(k0, k1, chunk):
                        c1 = min(c0 + chunk, k1)
                        loop(c0, c1)
                        bar.update(c1 - c0)
                        bar.set_description(f"t={self.time:.4g} s", refresh=False)
            else:
                loop(k0, k1)
        except _Failed as f:
            inst = self._instances[f.index]
            inst.mark_failed(f.status)
            if f.status == 2 and f.function == "fmi2DoStep" and inst.asks_to_terminate():
                # FMI 2.0 4.2.3: a discarded step with fmi2Terminated is the FMU ending the simulation, not an
                # error: the rows up to t_k are the run, and one more at the time the FMU reached inside the
                # step when it says (fmi2LastSuccessfulTime), as fmpy's simulate_fmu records it
                lines = inst.log_lines()
                t_k = self.time_of(f.k)
                t_last = self._final_row(inst, f.k)
                self.terminated_by = TerminationRequest(inst.name, t_k if t_last is None else t_last, f.k,
                                                        lines[-1] if lines else "", step_start=t_k)
                _log.info("component %s asked to end the simulation at t = %r s", inst.name,
                          self.terminated_by.time)
                for o in self._observers:
                    o.flush()
                return self.time
            self._raise_failure(FMICallError(inst.name, inst.fmi_name(f.function), f.status, self.time_of(f.k),
                                             inst.log_lines(),
                                             step_index=f.k))
        except AlgebraicLoopError as e:
            self._raise_failure(e)
        except BaseException:
            self._abort()
            raise
        for o in self._observers:
            o.flush()
        return self.time

    def _final_row(self, inst: FMUInstance, k: int) -> Optional[float]:
        """After ``inst`` ended the run inside the step from t_k: the time it reached, if later than t_k.

        Its outputs are read onto the bus (the others' stay as the bus holds them) and the
        observers get the row (:meth:`Observer.simulation_terminated`). None, and no row,
        when the FMU does not say a time in (t_k, t_k+1] or its outputs cannot be read.
        """
        t_k, t_next = self.time_of(k), self.time_of(k + 1)
        t_last = inst.last_successful_time()
        if t_last is None or not t_k < t_last <= t_next + 1e-9 * self.step_size:
            if t_last is not None and t_last != t_k:
                _log.info("component %s: fmi2LastSuccessfulTime = %r s is outside the step from t = %r s to %r s; "
                          "no row at it", inst.name, t_last, t_k, t_next)
            return None
        try:
            self._fetch(self._ports[inst.name], k + 1)
        except _Failed:
            _log.info("component %s: its outputs cannot be read after it ended the run; no row at t = %r s",
                      inst.name, t_last)
            return None
        for o in self._observers:
            o.simulation_terminated(t_last, self._bus)
        return t_last

    def steps_until(self, time: float) -> int:
        """Number of steps from t_k to the first communication point at or after ``time``.

        A ``time`` within 1e-9 steps of a communication point counts as that point.
        """
        target = (_decimal_fraction(time) * self._den - self._a) / self._b  # k of `time`, exact
        k_target = math.ceil(target - Fraction(1, 10 ** 9))
        return max(0, k_target - self._k)

    def step_until(self, time: float, progress: Optional[bool] = None) -> float:
        """Step to the first communication point at or after ``time``; returns it [s].

        If ``time`` is not on the grid t_0 + k h the run ends at the next grid point.
        """
        n = self.steps_until(time)
        target = self.time_of(self._k + n)
        if not math.isclose(target, time, rel_tol=1e-12, abs_tol=1e-12 * self.step_size):
            _log.info("t = %r is not a communication point; stepping to t = %r", time, target)
        return self.advance(n, progress)

    def run(self, stop_time: Optional[float] = None, progress: Optional[bool] = None) -> Optional[np.ndarray]:
        """Step to ``stop_time`` (default: the constructor's or the SSD's, else 1 s); return :attr:`result`.

        Raises
        ------
        ValueError
            If the stop time asked for (here, to the constructor or in the SSD) is not a
            communication point ``t_0 + k h`` (the run would end elsewhere); the message
            gives the nearest ones. Without any, the run goes to the first point at or
            after 1 s.
        """
        stop = stop_time if stop_time is not None else (self.stop_time if self.stop_time is not None else 1.0)
        if stop_time is not None or self.stop_time is not None:  # a stop time someone asked for (not our 1 s)
            self._check_on_grid(stop, "stop time")
        self.step_until(stop, progress)
        return self.result

    def _check_on_grid(self, time: float, what: str) -> None:
        k = (_decimal_fraction(time) * self._den - self._a) / self._b  # exact
        nearest = round(k)
        if abs(k - nearest) <= Fraction(1, 10 ** 9):
            return
        lo, hi = math.floor(k), math.ceil(k)
        raise ValueError(f"{what} {time!r} s is not a communication point of this run (t_0 = {self.start_time!r} s, "
                         f"step {self.step_size!r} s, {self.step_size_source}): the nearest are "
                         f"{self.time_of(lo)!r} s and {self.time_of(hi)!r} s. Give one of them, or a step that "
                         f"divides {time!r} - {self.start_time!r} s")

    # ------------------------------------------------------------------ values at run time
    def _resolve_name(self, name: str) -> Tuple[Optional[str], str]:
        comp = next((c for c in sorted(self.component_names, key=len, reverse=True) if name.startswith(c + ".")),
                    None)
        if comp is None:
            if any(c.name == name for c in self.structure.system.connectors):
                return None, name
            raise UnknownVariableError(name, close_matches(name, self._all_names()))
        var = name[len(comp) + 1:]
        if self._variable(comp, var) is None and why_not_carried(self.model_descriptions[comp], var):
            raise UnknownVariableError(name, reason=f"component {comp!r}: variable {var!r} "
                                                    f"{why_not_carried(self.model_descriptions[comp], var)}.")
        if self._variable(comp, var) is None:
            raise UnknownVariableError(name, close_matches(name, self._all_names()),
                                       reason=f"component {comp!r} has no variable {var!r}.")
        return comp, var

    def get_value(self, name: str) -> Any:
        """Current value of ``"component.variable"`` (or a system connector)."""
        self.initialize()
        if name in self._layout:
            i = self._layout.index(name)
            x = self._bus[i]
            t = self._layout.types[i]
            return bool(x) if t == "Boolean" else int(x) if t == "Integer" else float(x)
        comp, var = self._resolve_name(name)
        inst = self._instances[self.component_names.index(comp)]
        return inst.get_values([inst.variables[var]], time=self.time)[0]

    def set_value(self, name: str, value: Any) -> None:
        """Set an unconnected input, a tunable parameter or a system input between steps.

        The value is converted to the variable's type and takes effect in the next step.

        Raises
        ------
        ParameterBindingError
            If the variable is connected (the connection would overwrite it) or may
            not be changed in step mode.
        """
        self.initialize()
        comp, var = self._resolve_name(name)
        if comp is None:
            slot = self._system_slots.get(var)
            if slot is None:
                raise ParameterBindingError(f"system connector {var!r} is not an input", variable=var)
            self._bus[slot] = float(convert_value(value, self._layout.types[slot]))
            return
        v = self._variable(comp, var)
        if Endpoint(comp, var) in {l.target for l in self.links}:
            raise ParameterBindingError(f"{name} is connected; its source overwrites it every step",
                                        component=comp, variable=var)
        if not (v.causality == "input" or v.variability == "tunable"):
            raise ParameterBindingError(f"{name} (causality={v.causality}, variability={v.variability}) cannot be "
                                        "changed after initialization; only inputs and tunable parameters can "
                                        "(use reset(start_values=...) for the others)", component=comp, variable=var)
        try:
            converted = convert_value(value, v.type)
        except ValueError as e:
            raise ParameterBindingError(f"{name} is {v.type}: {e}", component=comp, variable=var) from None
        inst = self._instances[self.component_names.index(comp)]
        try:
            inst.set_values([(v, converted)], time=self.time)
        except FMICallError as e:
            self._raise_failure(e)

    # ------------------------------------------------------------------ reset, failure, close
    def reset(self, start_values: Optional[Mapping[str, Any]] = None, parameter_set=None) -> None:
        """Go back to t_0 and initialize again, keeping the extracted FMUs.

        Uses ``fmi2Reset`` when every instance allows it, else re-instantiates.
        The in-memory recorder is cleared; file recorders are closed (attach new
        ones for the next run).

        Parameters
        ----------
        start_values : dict, optional
            Updates the start values given to the constructor.
        parameter_set : optional
            Replaces the run-time parameter set(s).
        """
        if self._state == "closed":
            raise CosimError("the simulation is closed")
        if start_values:
            self._start_values.update(start_values)
        if parameter_set is not None:
            self._parameter_set_spec = parameter_set
        self._resolve_values(load_parameter_sets(self._parameter_set_spec, self.package))
        self._check_unconnected()
        self.terminated_by = None
        for inst in self._instances:
            if getattr(inst, "_terminate_request", None) is not None:
                inst._terminate_request = None
        for o in self._observers:
            o.simulation_reset()
        if self._state == "created":
            return
        reusable = self._state == "initialized" and all(i.state == STEPPING or i.state == "terminated"
                                                       for i in self._instances)
        if reusable:
            try:
                for inst in self._instances:
                    inst.reset()
            except FMICallError:
                reusable = False
        if not reusable:
            self._shutdown_instances()
            self._instances = []
            self._state = "created"
            self._initialize(reuse=False)
        else:
            self._initialize(reuse=True)

    @property
    def loop_statistics(self) -> List[LoopStatistics]:
        """Per loop solved by iteration (in the order of :attr:`loops`), how it was solved so far."""
        return [s.stats for s in self._loop_solvers]

    @property
    def initial_loop_statistics(self) -> List[LoopStatistics]:
        """Per loop of initialization mode solved by iteration (in the order of :attr:`initial_loops`)."""
        return [s.stats for s in self._init_loop_solvers]

    def _build_loop_solvers(self) -> None:
        self._loop_solvers, self._init_loop_solvers = [], []
        if self.algebraic_loops_mode != "iterate":
            for loop in self.loops + self.initial_loops:
                _log.info("%s: broken by a one-step delay", loop)
            return
        self._loop_solvers = [self._loop_solver(loop) for loop in self.loops]
        self._init_loop_solvers = [self._loop_solver(loop) for loop in self.initial_loops]
        for loop in self.loops + self.initial_loops:
            _log.info("%s: solved by iteration", loop)

    def _loop_solver(self, loop) -> LoopSolver:
        layout = self._layout
        ports = [self._ports[c] for c in loop.components]
        members = set(loop.connections)
        inside = [l for l in self.links if f"{l.source} -> {l.target}" in members]
        slots = np.array(sorted({layout.index(str(l.source)) for l in inside}), dtype=np.intp)

        def evaluate(k: int) -> None:
            for p in ports:
                self._push(p, k)
                self._fetch(p, k)

        return LoopSolver(loop, self._bus, slots, evaluate, self.time_of, rtol=self.loop_tolerance,
                          newton=all(l.type == "Real" for l in inside))

    def _raise_failure(self, error: FMICallError):
        self._abort()
        error.result = self.result
        raise error

    def _abort(self) -> None:
        """End the run after an error: close observers (flushing files), end every instance legally."""
        for o in self._observers:
            try:
                o.close()
            except Exception as e:  # keep ending the FMUs
                _log.error("closing observer %r failed: %s", o, e)
        self._shutdown_instances()
        self._state = "failed"

    def _shutdown_instances(self) -> None:
        fatal_sources = {i.unzipdir for i in self._instances if i.state == FATAL}
        for inst in self._instances:
            try:
                inst.shutdown(allow_calls=inst.unzipdir not in fatal_sources)
            except Exception as e:
                _log.error("ending instance %s failed: %s", inst.name, e)

    def close(self) -> None:
        """Terminate and free every instance, close the observers, remove the extracted files."""
        if self._state == "closed":
            return
        try:
            self._shutdown_instances()
            for o in self._observers:
                try:
                    o.close()
                except Exception as e:
                    _log.error("closing observer %r failed: %s", o, e)
        finally:
            self._state = "closed"
            self._finalizer()


def simulate_ssp(ssp: Union[str, os.PathLike], stop_time: Optional[float] = None,
                 step_size: Optional[float] = None, scheme: Optional[str] = None, parameter_set=None,
                 start_values: Optional[Mapping[str, Any]] = None, output: Optional[Sequence[str]] = None,
                 start_time: Optional[float] = None, recorders: Sequence[Observer] = (), decimation: int = 1,
                 order: Optional[Sequence[str]] = None, strict: bool = False, progress: bool = False,
                 ssd_name: Optional[str] = None, out_of_process=None,
                 model_exchange: Optional[Mapping[str, Any]] = None, tolerance: Optional[float] = None) -> np.ndarray:
    """Simulate an SSP system and return the results (FMPy-style).

    Parameters
    ----------
    ssp : str or os.PathLike
        ``.ssp`` archive, unpacked SSP folder, or ``.ssd`` file.
    stop_time : float, optional
        End time [s]. Default: the SSD's ``DefaultExperiment/@stopTime``, else 1 s.
    step_size : float, optional
        Communication step [s]; default from the SSD's annotations, else 5e-4 (2 kHz).
    scheme : {"gauss-seidel", "jacobi"}, optional
        Default from the SSD's annotation, else Gauss-Seidel.
    parameter_set : str, path, dict or sequence, optional
        Run-time parameter set(s) applied after the SSD's bindings (see :class:`Simulation`).
    start_values : dict, optional
        ``{"component.variable": value}``, applied last.
    output : sequence of str, optional
        Variables to return (default: every output of every component).
    start_time : float, optional
        t_0 [s]; default from the SSD, else 0.
    recorders : sequence of Observer, optional
        Further observers, e.g. ``[CSVRecorder("out.csv")]``.
    decimation : int, optional
        Keep every ``decimation``-th communication point in the returned array.
    order : sequence of str, optional
        Explicit Gauss-Seidel order.
    strict : bool, optional
        Refuse unconnected inputs without a set value and unmatched SSD parameter names.
    progress : bool, optional
        Show a progress bar.
    ssd_name : str, optional
        A non-default SSD of the package.
    out_of_process : sequence of str or dict, optional
        Components to run in child processes of their own (see :class:`Simulation`).
    model_exchange : dict, optional
        Components to run as FMI 2.0 model exchange, and how (see :class:`Simulation`).
    tolerance : float, optional
        Passed to every co-simulation FMU's ``fmi2SetupExperiment`` (default: each FMU's
        own ``DefaultExperiment`` tolerance, as fmpy does).

    Returns
    -------
    numpy.ndarray
        Structured array: ``time`` plus one field per variable
        (``"component.variable"``), one row per recorded communication point,
        starting at t_0.

    Raises
    ------
    FMICallError
        An FMU call failed; ``.result`` holds the rows recorded before.
    ConnectionCheckError
        The connections are inconsistent (all problems listed).
    ParameterBindingError
        A start value or parameter cannot be applied.

    Examples
    --------
    >>> import cosim
    >>> res = cosim.simulate_ssp("stewart-build/stewart.ssp", stop_time=1.0,
    ...                          start_values={"excitation.amplitude": 1e-3})   # doctest: +SKIP
    >>> res["time"][-1]                                                          # doctest: +SKIP
    1.0
    """
    sim = Simulation(ssp, step_size=step_size, scheme=scheme, order=order, start_time=start_time,
                     stop_time=stop_time, parameter_set=parameter_set, start_values=start_values, output=output,
                     recorders=recorders, decimation=decimation, strict=strict, ssd_name=ssd_name,
                     progress=progress, out_of_process=out_of_process, model_exchange=model_exchange,
                     tolerance=tolerance)
    try:
        return sim.run()
    finally:
        sim.close()
