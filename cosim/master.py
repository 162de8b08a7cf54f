"""The fixed-step co-simulation master: an SSP system of FMI 2.0 and FMI 3.0 co-simulation (and FMI 2.0
model-exchange) FMUs over FMPy.

FMI 3.0 components run through an adapter that presents them as FMI 2.0 ones
(:mod:`cosim.fmi3`, chosen in :mod:`cosim.components`).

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
   fixed-step loop, Gauss-Seidel or Jacobi.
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
    others' at t_k. See :func:`cosim.coupling.stepping_order` for how the order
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
(:mod:`cosim.recording`) see the bus after each step.

The compiled kernel
-------------------
When every FMU's library exports its functions natively (every FMI 2.0 co-simulation
FMU that fmpy loads does), the same loop runs in C (:mod:`cosim.kernel`): the master
hands it the bus, the ports above (function pointers, instances, value references, the
connection map with its linear transformations, the stepping order) and calls it for
runs of up to 4096 steps; it returns early when a call fails (the error path is the
Python loop's: same component, function, status, step) and after every block of bus
rows the observers asked for (rows at the steps that are multiples of their
:attr:`~cosim.recording.Observer.step_stride`, handed over by
:meth:`~cosim.recording.Observer.steps_complete`). The arithmetic is the Python loop's,
so the results are the same bits; ``Simulation(kernel=False)`` or
``STEWART_COSIM_KERNEL=0`` keep the Python loop, which also runs when no C compiler is
found (:attr:`Simulation.kernel_refusal` says why).

Model exchange
--------------
FMI 2.0 model-exchange components are integrated by the master over each
communication step (:mod:`cosim.model_exchange`): a component whose FMU offers model
exchange only always, one whose FMU offers both kinds only when asked (its SSD
annotation ``<sc:ModelExchange solver=... substeps=.../>``, or
``model_exchange={"plant": {...}}``, ``--model-exchange plant:solver=cvode``); otherwise
co-simulation. Such a component is a
:class:`~cosim.model_exchange.ModelExchangeInstance`, an adapter with
:class:`~cosim.instance.FMUInstance`'s interface whose ``functions["fmi2DoStep"]``
integrates (RK4 substeps by default, or CVODE) with the inputs held as set at t_k and
time, state, step and input events handled as FMI 2.0 says; its
``native_pointers = False`` tells a compiled loop that its functions are Python. The
stepping loops above are the same for both kinds. FMI 3.0 model-exchange components are
a :class:`~cosim.model_exchange3.FMI3ModelExchangeInstance`: the same integration and
events over FMI 3.0's functions, the variables mapped as for FMI 3.0 co-simulation.
"""
from __future__ import annotations

import ctypes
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

from .coupling import (Endpoint, Link, close_matches, dataflow_order, resolve_connections, stepping_order,
                       unconnected_inputs, variable_unit)
from .errors import (ConnectionCheckError, CosimError, FMICallError, ParameterBindingError, SSPError,
                     UnknownVariableError)
from .components import create_instance, create_model_exchange_instance, master_view, refuse_out_of_process
from .instance import FATAL, STEPPING, FMUInstance, double_pointer, install_log_dispatcher, int_pointer, \
    vr_array
from .model_exchange import component_settings
from .parameters import (assignments_from_mapping, assignments_from_sets, convert_value, resolve_values,
                         start_value_problems)
from .recording import BusLayout, MemoryRecorder, Observer
from .ssp import FMU_MIME_TYPE, SSPPackage, SystemStructure, binding_assignments, load_parameter_sets, read_ssd

__all__ = ["Simulation", "simulate_ssp", "DEFAULT_STEP_SIZE", "SCHEMES"]

_log = logging.getLogger("cosim.master")

#: default communication step [s] (2 kHz)
DEFAULT_STEP_SIZE = 5e-4
SCHEMES = ("gauss-seidel", "jacobi")
#: steps per call of the compiled kernel at most (a KeyboardInterrupt waits for the call to end)
_KERNEL_CHUNK = 4096
_SCHEME_ALIASES = {"gauss-seidel": "gauss-seidel", "gauss_seidel": "gauss-seidel", "gaussseidel": "gauss-seidel",
                   "gs": "gauss-seidel", "sequential": "gauss-seidel", "jacobi": "jacobi", "parallel": "jacobi"}


class _Failed(Exception):
    """Internal: a raw FMI call in the loop returned > fmi2Warning."""

    def __init__(self, index: int, function: str, status: int, k: int):
        self.index, self.function, self.status, self.k = index, function, status, k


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
    time: float
    step_index: int
    message: str = ""

    def __str__(self) -> str:
        return (f"component {self.component!r} asked to end the simulation at t = {self.time!r} s"
                + (f" ({self.message})" if self.message else ""))


class _Port:
    """Preallocated exchange buffers of one FMU (built once, used every step)."""

    __slots__ = ("index", "instance", "real_in_src", "real_in_buf", "real_in_vr", "real_in_n", "real_in_ptr",
                 "transform", "disc_in", "real_out_vr", "real_out_n", "real_out_ptr", "disc_out",
                 "set_args", "get_args", "comp")


class Simulation:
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
        (:func:`cosim.coupling.stepping_order`).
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
        Further observers (:class:`~cosim.recording.CSVRecorder`, ...).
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
        Step with the compiled kernel (:mod:`cosim.kernel`). Default (None): when it can
        be compiled or is compiled already, unless ``STEWART_COSIM_KERNEL=0``; False: the
        Python loop; True: the kernel or a :class:`~cosim.errors.CosimError` saying why
        not. The results are the same bits either way.
    out_of_process : sequence of str or dict, optional
        Components whose FMU runs in a child process of its own (:mod:`cosim.proxy`),
        as names, or ``{name: timeout}`` with the seconds to wait for any answer
        (default 60). A crash or ``exit()`` of such an FMU, or no answer in time,
        ends the run with :class:`~cosim.errors.FMICallError` (fmi2Fatal) naming the
        component and the time, instead of ending the master's process. Needs a C
        compiler (the proxy is compiled on first use into ``build/.proxy``). Default:
        the SSD's ``sc:OutOfProcess`` annotation elements (:mod:`cosim.ssp`), else
        none; an empty list overrides the SSD.
    model_exchange : dict, optional
        ``{component: settings}``: run these components as FMI 2.0 model exchange, the
        master integrating them (:mod:`cosim.model_exchange`); settings is a dict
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

    Examples
    --------
    >>> with Simulation("build/stewart.ssp", parameter_set="passive") as sim:   # doctest: +SKIP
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
                 model_exchange: Optional[Mapping[str, Any]] = None, tolerance: Optional[float] = None):
        self._model_exchange_option = dict(model_exchange or {})
        self.package = SSPPackage(ssp)
        self.structure: SystemStructure = read_ssd(self.package, ssd_name)
        settings = self.structure.settings
        de = self.structure.default_experiment
        if tolerance is not None and not (tolerance > 0 and math.isfinite(tolerance)):
            raise ValueError(f"tolerance must be a positive number, not {tolerance!r}")
        self._tolerance_option = None if tolerance is None else float(tolerance)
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
        #: ended there, cleanly, with every row up to that point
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
            md = master_view(comp.name, comp.source, md)  # FMI 3.0 co-simulation: seen as FMI 2.0 (cosim.fmi3)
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
        # which components the master integrates (FMI 2.0 model exchange), and how (cosim.model_exchange)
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

    def _setup_out_of_process(self, spec, what: str) -> None:
        """Folders that load the named components through the proxy (:mod:`cosim.proxy`)."""
        from .proxy import build_proxy, normalize_out_of_process, prepare_out_of_process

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

    def _check_unconnected(self) -> None:
        fed = {l.target for l in self.links}
        loose = []
        for comp in self.component_names:
            for v in self.model_descriptions[comp].modelVariables:
                if v.causality == "input" and Endpoint(comp, v.name) not in fed and (comp, v.name) not in self._values:
                    loose.append((f"{comp}.{v.name}", v.start))
        self.warnings = list(self._connection_warnings) + list(self._binding_warnings) + [
            f"input {n} is not connected and no value is set for it; it keeps its start value {s}"
            for n, s in loose]
        for n, s in loose:
            _log.info("input %s is not connected; it keeps its start value %s", n, s)
        if self.strict and loose:
            raise ConnectionCheckError([
                f"input {n} is not connected and no value is set for it (start value {s}); connect it, or set "
                f"it deliberately with start_values={{{n!r}: ...}} or a parameter binding" for n, s in loose])

    def _check_order(self, order: Sequence[str], from_ssd: bool = False) -> None:
        names = set(self.component_names)
        unknown = [n for n in order if n not in names]
        missing = [n for n in self.component_names if n not in order]
        dupes = sorted({n for n in order if list(order).count(n) > 1})
        if unknown or missing or dupes:
            parts = []
            if unknown:
                parts.append("unknown components " + ", ".join(
                    f"{n!r}" + (f" (did you mean {close_matches(n, names)[0]!r}?)" if close_matches(n, names) else "")
                    for n in unknown))
            if missing:
                parts.append(f"missing {missing}")
            if dupes:
                parts.append(f"repeated {dupes}")
            message = "the stepping order must name every component exactly once: " + "; ".join(parts)
            if from_ssd:  # a hand edit of the SSD, typically: say where, and what to do
                raise SSPError(message + ". Fix the stepping-order annotation (its step elements) to list the "
                               "system's components, or delete it to let the master derive the order from the "
                               "connections", file=self.structure.origin,
                               element="ssc:Annotation")
            raise ValueError(message)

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

    # ------------------------------------------------------------------ bus layout and ports
    def _variable(self, comp: str, name: str):
        return next((v for v in self.model_descriptions[comp].modelVariables if v.name == name), None)

    def _requested(self) -> List[str]:
        names: List[str] = []
        for o in self._observers:
            names += list(o.requested_variables())
        return names

    def _build_layout(self) -> None:
        layout = BusLayout()
        self._fetch_real: Dict[str, List[Any]] = {c: [] for c in self.component_names}
        self._fetch_disc: Dict[str, Dict[str, List[Any]]] = {c: {"Integer": [], "Boolean": []}
                                                             for c in self.component_names}
        extra: Dict[str, List[Any]] = {c: [] for c in self.component_names}
        system_connectors = {c.name: c for c in self.structure.system.connectors}
        for name in self._requested():
            comp = next((c for c in sorted(self.component_names, key=len, reverse=True)
                         if name.startswith(c + ".")), None)
            if comp is None:
                if name in system_connectors:
                    continue
                raise UnknownVariableError(name, close_matches(name, self._all_names()))
            v = self._variable(comp, name[len(comp) + 1:])
            if v is None:
                raise UnknownVariableError(name, close_matches(name, self._all_names()),
                                           reason=f"component {comp!r} has no variable {name[len(comp) + 1:]!r}.")
            if v.type == "String":
                raise UnknownVariableError(name, reason=f"{name} is a String; only numbers can be recorded.")
            if v.causality != "output" and v not in extra[comp]:
                extra[comp].append(v)
        for comp in self.component_names:
            md = self.model_descriptions[comp]
            chosen = [v for v in md.modelVariables if v.causality == "output" and v.type != "String"]
            chosen += [v for v in extra[comp] if v not in chosen]
            for t in ("Real", "Integer", "Boolean"):
                for v in chosen:
                    vt = "Integer" if v.type == "Enumeration" else v.type
                    if vt != t:
                        continue
                    layout.add(f"{comp}.{v.name}", vt, variable_unit(v))
                    (self._fetch_real[comp] if t == "Real" else self._fetch_disc[comp][t]).append(v)
                    if v.causality == "output":
                        layout.default.append(f"{comp}.{v.name}")
        self._system_slots: Dict[str, int] = {}
        for c in self.structure.system.connectors:
            if c.kind == "input":
                self._system_slots[c.name] = layout.add(c.name, c.type or "Real", c.unit)
        for l in self.links:
            if l.target.component is None:
                layout.aliases[l.target.name] = layout.index(str(l.source))
        self._layout = layout

    def _all_names(self) -> List[str]:
        names = [f"{c}.{v.name}" for c in self.component_names for v in self.model_descriptions[c].modelVariables]
        return names + [c.name for c in self.structure.system.connectors]

    def _build_ports(self) -> None:
        layout = self._layout
        self._bus = np.zeros(len(layout), dtype=np.float64)
        self._ports: Dict[str, _Port] = {}
        links_to: Dict[str, List[Link]] = {c: [] for c in self.component_names}
        for l in self.links:
            if l.target.component is not None:
                links_to[l.target.component].append(l)
        for i, inst in enumerate(self._instances):
            comp = inst.name
            p = _Port()
            p.index, p.instance, p.comp = i, inst, inst.component
            # inputs (Real)
            # inputs sorted by their source slot: the value-reference array may be in any order,
            # and sources that come out consecutive are passed to fmi2SetReal straight from the bus
            real = sorted((l for l in links_to[comp] if l.type == "Real"), key=lambda l: layout.index(str(l.source)))
            p.real_in_n = len(real)
            if real:
                src = np.array([layout.index(str(l.source)) for l in real], dtype=np.intp)
                p.real_in_vr = vr_array([inst.variables[l.target.name].valueReference for l in real])
                identity = all(l.is_identity for l in real)
                p.transform = None if identity else (np.array([l.factor for l in real]),
                                                     np.array([l.offset for l in real]))
                if identity and np.array_equal(src, np.arange(src[0], src[0] + len(src))):
                    p.real_in_src = p.real_in_buf = None  # zero copy
                    p.real_in_ptr = double_pointer(self._bus, int(src[0]))
                else:
                    p.real_in_src = src
                    p.real_in_buf = np.zeros(len(real))
                    p.real_in_ptr = double_pointer(p.real_in_buf)
                p.set_args = (inst.component, p.real_in_vr, len(real), p.real_in_ptr)
            else:
                p.real_in_src = p.real_in_buf = p.real_in_vr = p.real_in_ptr = p.set_args = p.transform = None
            # inputs (Integer, Boolean)
            disc_in = []
            for t in ("Integer", "Boolean"):
                ls = [l for l in links_to[comp] if ("Integer" if l.type == "Enumeration" else l.type) == t]
                if ls:
                    ibuf = np.zeros(len(ls), dtype=np.int32)
                    disc_in.append((t, np.array([layout.index(str(l.source)) for l in ls], dtype=np.intp),
                                    np.zeros(len(ls)), ibuf,
                                    (inst.component, vr_array([inst.variables[l.target.name].valueReference
                                                               for l in ls]), len(ls), int_pointer(ibuf))))
            p.disc_in = disc_in or None
            # outputs (Real): one fmi2GetReal into the bus slice
            fr = self._fetch_real[comp]
            p.real_out_n = len(fr)
            if fr:
                offset = layout.index(f"{comp}.{fr[0].name}")
                p.real_out_vr = vr_array([v.valueReference for v in fr])
                p.real_out_ptr = double_pointer(self._bus, offset)
                p.get_args = (inst.component, p.real_out_vr, len(fr), p.real_out_ptr)
            else:
                p.real_out_vr = p.real_out_ptr = p.get_args = None
            disc_out = []
            for t in ("Integer", "Boolean"):
                vs = self._fetch_disc[comp][t]
                if vs:
                    offset = layout.index(f"{comp}.{vs[0].name}")
                    ibuf = np.zeros(len(vs), dtype=np.int32)
                    disc_out.append((t, ibuf, self._bus[offset:offset + len(vs)],
                                     (inst.component, vr_array([v.valueReference for v in vs]), len(vs),
                                      int_pointer(ibuf))))
            p.disc_out = disc_out or None
            self._ports[comp] = p
        by_name = {p.instance.name: p for p in self._ports.values()}
        self._step_ports = [by_name[c] for c in self.order]
        self._init_ports = [by_name[c] for c in self.init_order]

    # ------------------------------------------------------------------ exchange helpers (slow path)
    def _push(self, p: _Port, k: int) -> None:
        """Gather a component's connected inputs from the bus and set them."""
        bus = self._bus
        if p.real_in_n:
            if p.real_in_src is not None:
                bus.take(p.real_in_src, out=p.real_in_buf, mode="clip")
            if p.transform is not None:
                np.multiply(p.real_in_buf, p.transform[0], out=p.real_in_buf)
                np.add(p.real_in_buf, p.transform[1], out=p.real_in_buf)
            status = p.instance.functions["fmi2SetReal"](*p.set_args)
            if status > 1:
                raise _Failed(p.index, "fmi2SetReal", status, k)
        if p.disc_in is not None:
            self._push_discrete(p, k)

    def _push_discrete(self, p: _Port, k: int) -> None:
        for t, src, fbuf, ibuf, args in p.disc_in:
            self._bus.take(src, out=fbuf, mode="clip")
            if t == "Boolean":
                np.not_equal(fbuf, 0.0, out=fbuf)
            np.copyto(ibuf, fbuf, casting="unsafe")
            status = p.instance.functions[f"fmi2Set{t}"](*args)
            if status > 1:
                raise _Failed(p.index, f"fmi2Set{t}", status, k)

    def _fetch(self, p: _Port, k: int) -> None:
        """Read a component's outputs (and recorded variables) into the bus."""
        if p.get_args is not None:
            status = p.instance.functions["fmi2GetReal"](*p.get_args)
            if status > 1:
                raise _Failed(p.index, "fmi2GetReal", status, k)
        if p.disc_out is not None:
            self._fetch_discrete(p, k)

    def _fetch_discrete(self, p: _Port, k: int) -> None:
        for t, ibuf, view, args in p.disc_out:
            status = p.instance.functions[f"fmi2Get{t}"](*args)
            if status > 1:
                raise _Failed(p.index, f"fmi2Get{t}", status, k)
            np.copyto(view, ibuf)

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
            for inst in self._instances:
                inst.exit_initialization_mode(t0)
            for p in self._init_ports:
                self._fetch(p, 0)
        except _Failed as f:
            inst = self._instances[f.index]
            inst.mark_failed(f.status)
            self._raise_failure(FMICallError(inst.name, inst.fmi_name(f.function), f.status, t0, inst.log_lines(),
                                             step_index=0))
        except FMICallError as e:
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

    def _initial_exchange(self) -> None:
        for p in self._init_ports:
            self._fetch(p, 0)
        max_passes = len(self._init_ports) + 1
        for _ in range(max_passes):
            before = self._bus.copy()
            for p in self._init_ports:
                self._push(p, 0)
                self._fetch(p, 0)
            if np.array_equal(before, self._bus, equal_nan=True):
                return
        _log.warning("initial values did not settle after %d exchanges (an algebraic loop in initialization "
                     "mode?); continuing with the last values", max_passes)

    # ------------------------------------------------------------------ stepping
    def _loop_gauss_seidel(self, k0: int, k1: int) -> None:
        bus, ports, hooks = self._bus, self._step_ports, self._step_hooks
        take, mul, add = bus.take, np.multiply, np.add
        a, b, den, h = self._a, self._b, self._den, self.step_size
        entries = [(p, p.real_in_src, p.real_in_buf, p.set_args, p.transform, p.disc_in,
                    p.instance.functions["fmi2SetReal"], p.instance.functions["fmi2DoStep"], p.comp,
                    p.instance.functions["fmi2GetReal"], p.get_args, p.disc_out) for p in ports]
        for k in range(k0, k1):
            t = (a + k * b) / den
            for p, src, buf, set_args, tr, disc_in, set_real, do_step, comp, get_real, get_args, disc_out in entries:
                if set_args is not None:
                    if src is not None:
                        take(src, out=buf, mode="clip")
                        if tr is not None:
                            mul(buf, tr[0], out=buf)
                            add(buf, tr[1], out=buf)
                    s = set_real(*set_args)
                    if s > 1:
                        raise _Failed(p.index, "fmi2SetReal", s, k)
                if disc_in is not None:
                    self._push_discrete(p, k)
                s = do_step(comp, t, h, 1)
                if s > 1:
                    raise _Failed(p.index, "fmi2DoStep", s, k)
                if get_args is not None:
                    s = get_real(*get_args)
                    if s > 1:
                        raise _Failed(p.index, "fmi2GetReal", s, k + 1)
                if disc_out is not None:
                    self._fetch_discrete(p, k + 1)
            self._k = k1_ = k + 1
            t1 = (a + k1_ * b) / den
            for hook in hooks:
                hook(k1_, t1, bus)

    def _loop_jacobi(self, k0: int, k1: int) -> None:
        bus, ports, hooks = self._bus, self._step_ports, self._step_hooks
        take, mul, add = bus.take, np.multiply, np.add
        a, b, den, h = self._a, self._b, self._den, self.step_size
        inputs = [(p, p.real_in_src, p.real_in_buf, p.set_args, p.transform, p.disc_in,
                   p.instance.functions["fmi2SetReal"]) for p in ports]
        steps = [(p, p.instance.functions["fmi2DoStep"], p.comp) for p in ports]
        outputs = [(p, p.instance.functions["fmi2GetReal"], p.get_args, p.disc_out) for p in ports]
        for k in range(k0, k1):
            t = (a + k * b) / den
            for p, src, buf, set_args, tr, disc_in, set_real in inputs:
                if set_args is not None:
                    if src is not None:
                        take(src, out=buf, mode="clip")
                        if tr is not None:
                            mul(buf, tr[0], out=buf)
                            add(buf, tr[1], out=buf)
                    s = set_real(*set_args)
                    if s > 1:
                        raise _Failed(p.index, "fmi2SetReal", s, k)
                if disc_in is not None:
                    self._push_discrete(p, k)
            for p, do_step, comp in steps:
                s = do_step(comp, t, h, 1)
                if s > 1:
                    raise _Failed(p.index, "fmi2DoStep", s, k)
            for p, get_real, get_args, disc_out in outputs:
                if get_args is not None:
                    s = get_real(*get_args)
                    if s > 1:
                        raise _Failed(p.index, "fmi2GetReal", s, k + 1)
                if disc_out is not None:
                    self._fetch_discrete(p, k + 1)
            self._k = k1_ = k + 1
            t1 = (a + k1_ * b) / den
            for hook in hooks:
                hook(k1_, t1, bus)

    # ------------------------------------------------------------------ the compiled kernel
    def _kernel_plan(self):
        """The compiled kernel's plan, built on first use, or None: the Python loop steps.

        Decided once per instantiation (not on every :meth:`advance`: a caller stepping one
        step at a time pays for it once)."""
        if self._plan is not None or self._kernel_decided:
            return self._plan
        from . import kernel as sk

        reason = None
        if self._kernel_option is False:
            reason = "Simulation(kernel=False)"
        elif self._kernel_option is None and not sk.kernel_enabled():
            reason = "STEWART_COSIM_KERNEL=0 in the environment"
        else:
            for p in self._ports.values():
                fns = [p.instance.functions.get(f) for f in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")]
                if getattr(p.instance, "native_pointers", True) is False or \
                        not all(isinstance(f, ctypes._CFuncPtr) for f in fns):
                    reason = f"component {p.instance.name!r} has no native FMI functions to call"
                    break
        if reason is None:
            try:
                lib = sk.load_kernel()
            except sk.KernelUnavailable as e:
                reason = str(e)
        if reason is not None:
            if self._kernel_option is True:
                raise CosimError(f"Simulation(kernel=True), but the compiled stepping kernel cannot be used: {reason}")
            _log.info("stepping in Python: %s", reason)
            self.kernel_refusal = reason
            self._kernel_decided = True
            return None
        self.kernel_refusal = None
        self._plan = self._build_plan(sk)
        self._sk_run = lib.sk_run
        return self._plan

    def _build_plan(self, sk):
        """Translate the ports (:meth:`_build_ports`) into the kernel's C structures."""
        bus = self._bus
        base = bus.ctypes.data
        keep: List[Any] = []  # every buffer the plan points into, alive as long as the plan

        def addr(obj) -> Optional[int]:
            if obj is None:
                return None
            keep.append(obj)
            if isinstance(obj, np.ndarray):
                return obj.ctypes.data
            return ctypes.cast(obj, ctypes.c_void_p).value

        def fn(f) -> int:
            return ctypes.cast(f, ctypes.c_void_p).value

        def slot(pointer) -> int:
            return (ctypes.cast(pointer, ctypes.c_void_p).value - base) // 8

        ports = (sk.SkPort * len(self._step_ports))()
        for q, p in zip(ports, self._step_ports):
            f = p.instance.functions
            q.index, q.component = p.index, p.comp.value
            q.set_real, q.get_real, q.do_step = fn(f["fmi2SetReal"]), fn(f["fmi2GetReal"]), fn(f["fmi2DoStep"])
            if p.set_args is not None:
                q.n_in, q.in_vr = p.real_in_n, addr(p.real_in_vr)
                if p.real_in_src is None:
                    q.in_offset = slot(p.real_in_ptr)
                else:
                    src = np.ascontiguousarray(p.real_in_src, dtype=np.intp)
                    q.in_src, q.in_buf = addr(src), addr(p.real_in_buf)
                    if p.transform is not None:
                        q.factor = addr(np.ascontiguousarray(p.transform[0], dtype=np.float64))
                        q.offset = addr(np.ascontiguousarray(p.transform[1], dtype=np.float64))
            if p.get_args is not None:
                q.n_out, q.out_vr, q.out_offset = p.real_out_n, addr(p.real_out_vr), slot(p.real_out_ptr)
            if p.disc_in is not None:
                d = (sk.SkDiscrete * len(p.disc_in))()
                for e, (t, src, _fbuf, ibuf, args) in zip(d, p.disc_in):
                    src = np.ascontiguousarray(src, dtype=np.intp)
                    e.set, e.boolean, e.n = fn(f[f"fmi2Set{t}"]), int(t == "Boolean"), args[2]
                    e.vr, e.src, e.buf = addr(args[1]), addr(src), addr(ibuf)
                keep.append(d)
                q.n_disc_in, q.disc_in = len(p.disc_in), d
            if p.disc_out is not None:
                d = (sk.SkDiscrete * len(p.disc_out))()
                for e, (t, ibuf, view, args) in zip(d, p.disc_out):
                    e.get, e.boolean, e.n = fn(f[f"fmi2Get{t}"]), int(t == "Boolean"), args[2]
                    e.vr, e.buf, e.offset = addr(args[1]), addr(ibuf), (view.ctypes.data - base) // 8
                keep.append(d)
                q.n_disc_out, q.disc_out = len(p.disc_out), d
        plan = sk.SkPlan()
        plan.version, plan.jacobi = sk.VERSION, int(self.scheme == "jacobi")
        plan.n_ports, plan.ports, plan.bus, plan.n_bus = len(ports), ports, base, len(bus)
        plan.h, plan.a, plan.b, plan.den = self.step_size, 0, 0, 1
        keep.append(ports)
        self._plan_keep = keep
        # observers see the bus after their steps: rows of it, handed over in blocks
        rows = max(16, min(4096, (1 << 19) // max(len(bus), 1)))
        self._record = np.zeros((rows, len(bus)))
        self._record_k = np.zeros(rows, dtype=np.int64)
        self._record_t = np.zeros(rows)
        plan.record, plan.record_k, plan.record_t = (self._record.ctypes.data, self._record_k.ctypes.data,
                                                     self._record_t.ctypes.data)
        return plan

    def _loop_kernel(self, k0: int, k1: int) -> None:
        from .kernel import FUNCTIONS, exact_time_grid, stride_of

        plan, run, observers = self._plan, self._sk_run, self._hook_observers
        plan.stride = stride_of(observers)
        # a durable recorder writes each row as its step completes (a crash of the process keeps it):
        # the kernel then hands over every recorded row at once, not in blocks
        durable = any(getattr(o, "durable", False) for o in observers)
        plan.record_rows = (1 if durable else len(self._record)) if observers else 0
        ref = ctypes.byref(plan)
        a, b, den = self._a, self._b, self._den
        exact = exact_time_grid(a, b, den, k1)
        if exact:
            plan.a, plan.b, plan.den, plan.times = a, b, den, None
        k = k0
        while k < k1:
            k_end = min(k1, k + _KERNEL_CHUNK)  # back in Python at least this often (KeyboardInterrupt)
            if not exact:
                times = np.array([(a + j * b) / den for j in range(k, k_end + 1)])
                plan.times = times.ctypes.data
            reached = run(ref, k, k_end)
            self._k = reached
            n = plan.rows
            if n:
                ks, ts, rows = self._record_k[:n], self._record_t[:n], self._record[:n]
                for o in observers:
                    o.steps_complete(ks, ts, rows)
            if plan.fail_port >= 0:
                raise _Failed(plan.fail_port, FUNCTIONS.get(plan.fail_function, "fmi2?"), plan.fail_status,
                              plan.fail_k)
            k = reached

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
                # error (fmpy stops there too): the rows up to t_k are the run
                lines = inst.log_lines()
                self.terminated_by = TerminationRequest(inst.name, self.time_of(f.k), f.k,
                                                        lines[-1] if lines else "")
                _log.info("component %s asked to end the simulation at t = %r s", inst.name, self.time_of(f.k))
                for o in self._observers:
                    o.flush()
                return self.time
            self._raise_failure(FMICallError(inst.name, inst.fmi_name(f.function), f.status, self.time_of(f.k),
                                             inst.log_lines(),
                                             step_index=f.k))
        except BaseException:
            self._abort()
            raise
        for o in self._observers:
            o.flush()
        return self.time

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
    >>> res = cosim.simulate_ssp("build/stewart.ssp", stop_time=1.0,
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
