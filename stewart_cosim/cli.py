"""The ``stewart-cosim`` command line: build, run, validate and inspect the co-simulation.

Subcommands are registered, not hard-wired: :func:`build_parser` calls every
function in :data:`COMMANDS` (this module's own: ``build``, ``run``, ``validate``,
``params``) and then the ``add_parser`` of every module named in
:data:`COMMAND_MODULES`. A registration function has the signature
``add_parser(subparsers) -> argparse.ArgumentParser``; it adds one subcommand
with ``subparsers.add_parser(name, help=..., description=..., epilog=...)`` and
sets its handler with ``parser.set_defaults(func=handler)``, where
``handler(args) -> int`` returns the exit code. Handlers may raise the typed
errors of :mod:`cosim.errors` (and :class:`stewart_cosim.build.BuildError`); :func:`main`
prints them and maps them to the exit codes of :data:`EXIT_CODES`. The helpers
:func:`add_system_arguments` and :func:`open_system` give a new subcommand the
same ``SSP``, ``--parameter-set``, ``--set`` and ``--build-dir`` handling as
``run``.

To add a subcommand from another module (say ``cosim/experiments/cli.py``)::

    def add_parser(subparsers):
        p = subparsers.add_parser("frf", help="...", description="...")
        stewart_cosim.cli.add_system_arguments(p)
        p.set_defaults(func=_frf)
        return p

and append ``"stewart_cosim.experiments.cli"`` to :data:`COMMAND_MODULES` (or call
:func:`register` with the function before :func:`main` runs).

Exit codes
----------
0 success; 1 ``validate`` found problems; 2 command-line usage error; 3 an FMI
call failed (:class:`~cosim.errors.FMICallError`); 4 connection check failed
(:class:`~cosim.errors.ConnectionCheckError`); 5 malformed or unsupported SSP
(:class:`~cosim.errors.SSPError`); 6 a parameter or start value cannot be applied
(:class:`~cosim.errors.ParameterBindingError`), or the named parameter set is not in the package
(:class:`~cosim.errors.UnknownParameterSetError`); 7 unknown variable name
(:class:`~cosim.errors.UnknownVariableError`); 8 an FMU build failed
(:class:`~stewart_cosim.build.BuildError`); 9 any other error of the master
(:class:`~cosim.errors.CosimError`) or a missing optional package; 10 the Dask cluster could
not run the work (:class:`~cosim.analysis.cluster.ClusterError`); 130 interrupted;
141 standard output closed early (``| head``).

Output goes to stdout (results, reports, JSON); errors and notes about side effects
(packing a folder) to stderr.
"""
from __future__ import annotations

import argparse
import importlib
import json
import logging
import math
import os
import re
import sys
import textwrap
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from cosim import __version__
from stewart_cosim.build import FMU_SOURCES, BuildError
from cosim.analysis.cluster import ClusterError
from cosim.errors import (ConnectionCheckError, CosimError, FMICallError, ParameterBindingError, SSPError,
                          UnknownParameterSetError, UnknownVariableError, close_matches)
from cosim.master.container import ExportError
from cosim.master.recording import MemoryRecorder
from stewart_cosim.system import DEFAULT_BUILD, PACKAGE_NAME

__all__ = ["main", "build_parser", "register", "COMMANDS", "COMMAND_MODULES", "EXIT_CODES", "add_system_arguments",
           "open_system", "UsageError"]

PROG = "stewart-cosim"

EXIT_OK = 0
EXIT_PROBLEMS = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141

#: error class -> (exit code, what failed, what to do); checked in this order (most specific first)
EXIT_CODES: List[Tuple[type, int, str, str]] = [
    (FMICallError, 3, "an FMI call failed",
     "See the FMU's log above; results recorded up to the failure were written (NAME.partial.csv)."),
    (ConnectionCheckError, 4, "the system's connections are inconsistent",
     "Fix the connections or connectors in the SSD (or the FMU that does not match them); "
     "`stewart-cosim validate SSP` lists every problem."),
    (ParameterBindingError, 6, "a parameter or start value cannot be applied",
     "Check the name and value (--set component.variable=value, --parameter-set NAME); "
     "`stewart-cosim params` lists every parameter with its unit."),
    (UnknownParameterSetError, 6, "the parameter set is unknown",
     "Give one of the package's parameter sets (listed above) or an .ssv file to --parameter-set; "
     "`stewart-cosim validate SSP` lists the package's files."),
    (SSPError, 5, "the SSP cannot be used",
     "Check the file named above; `stewart-cosim validate SSP` checks it against the SSP 1.0 schemas."),
    (UnknownVariableError, 7, "a variable name is unknown",
     "Names are component.variable (e.g. plant.payload.pose[1], see fmus/INTERFACE.md); "
     "`stewart-cosim params` lists the parameters."),
    (BuildError, 8, "building an FMU failed",
     "Building needs pythonfmu 0.7.0 and a C compiler for the FMUs' binary (without one the build warns and "
     "keeps pythonfmu's, Python hosts only); see fmus/README.md."),
    (ClusterError, 10, "the Dask cluster could not run the work", ""),
    (ExportError, 9, "the system cannot be exported as one FMU",
     "`stewart-cosim export` runs compiled C FMUs only: use the native components (ssp/native.ssd)."),
    (CosimError, 9, "the co-simulation failed", "See the message above."),
]

EXIT_CODE_HELP = """\
exit codes:
  0    success
  1    validate found problems
  2    usage error (bad option or value)
  3    an FMI call failed (FMICallError; partial results go to NAME.partial.csv)
  4    connection check failed (ConnectionCheckError)
  5    malformed or unsupported SSP (SSPError)
  6    a parameter or start value cannot be applied (ParameterBindingError), or the
       parameter set named is not in the package (UnknownParameterSetError)
  7    unknown variable name (UnknownVariableError)
  8    an FMU build failed (BuildError)
  9    other co-simulation error, or a missing optional package (e.g. h5py)
  10   the Dask cluster could not run the work (--scheduler unreachable, no workers, points lost)
  130  interrupted (Ctrl-C; partial results go to NAME.partial.csv)
  141  standard output closed early (e.g. piped into head)"""

WORKFLOW = """\
typical workflow:
  stewart-cosim build                         # FMUs -> stewart-build/fmus, system -> stewart-build/StewartIsolation.ssp
  stewart-cosim validate stewart-build/StewartIsolation.ssp
  stewart-cosim params                        # every parameter, its unit and where it comes from
  stewart-cosim run stewart-build/StewartIsolation.ssp --stop-time 1 --plot stewart-build/results/run.png
  stewart-cosim run --parameter-set passive --stop-time 1 --csv stewart-build/results/passive.csv
  stewart-cosim frf --in excitation.base.pose[1] --out plant.payload.pose[1] -p passive
  stewart-cosim reproduce --out results       # the paper's Figs. 6-9, report.md + results.json
  stewart-cosim regress                       # standard scenarios against stored references

The default system (ssp/SystemStructure.ssd): the Stewart platform plant, the MIMO
LADRC controller (w_o = w_c = 500 rad/s) and a base excitation (x sine, 0.1 mm at
60.6 rad/s), at 2 kHz. Every command builds and packs it on first use when no
SSP is given. `stewart-cosim COMMAND --help` explains each command.
"""


class UsageError(Exception):
    """A command-line value that the parser could not check (exit code 2)."""


# --------------------------------------------------------------------------- registration
#: Functions ``add_parser(subparsers) -> ArgumentParser`` that add the subcommands, in --help order.
COMMANDS: List[Callable[[Any], argparse.ArgumentParser]] = []

#: Modules imported by :func:`build_parser`; each defines ``add_parser(subparsers)`` for its own
#: subcommand(s). This is the hook for subcommands that live with their code elsewhere.
COMMAND_MODULES: List[str] = ["stewart_cosim.experiments.cli", "stewart_cosim.export", "stewart_cosim.init_cmd",
                             "stewart_cosim.io_cli"]


def register(add_parser: Callable[[Any], argparse.ArgumentParser]) -> Callable[[Any], argparse.ArgumentParser]:
    """Register a subcommand's ``add_parser(subparsers)`` (usable as a decorator)."""
    if add_parser not in COMMANDS:
        COMMANDS.append(add_parser)
    return add_parser


class _Parser(argparse.ArgumentParser):
    """argparse's parser, whose "invalid choice" (a mistyped command, --scheme, ...) says "did you mean"."""

    def error(self, message: str):
        m = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
        if m:
            hint = close_matches(m.group(1), re.findall(r"'([^']*)'", m.group(2)), n=1)
            if hint:
                message += f"; did you mean {hint[0]!r}?"
        super().error(message)


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Keep the descriptions' line breaks; show defaults where the help mentions them."""

    def __init__(self, prog: str):
        super().__init__(prog, max_help_position=32, width=100)


def build_parser() -> argparse.ArgumentParser:
    """The ``stewart-cosim`` parser with every registered subcommand."""
    parser = _Parser(
        prog=PROG, formatter_class=_Formatter,
        description="FMI 2.0 co-simulation of a hybrid six-axis Stewart vibration isolation platform "
                    "with a MIMO LADRC controller:\nbuild the FMUs, pack, validate and run the SSP system, "
                    "list its parameters, measure frequency responses, reproduce the paper, regression-test.",
        epilog=WORKFLOW + "\n" + EXIT_CODE_HELP)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for add in COMMANDS:
        add(sub)
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_parser(sub)
    return parser


# --------------------------------------------------------------------------- shared arguments
def _positive_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (x > 0 and math.isfinite(x)):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number")
    return x


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 1")
    return n


def add_system_arguments(p: argparse.ArgumentParser, positional: bool = True) -> None:
    """Add the system selection shared by the subcommands that open an SSP.

    ``SSP`` (positional, optional; or ``--ssp`` with ``positional=False``),
    ``--parameter-set NAME`` (repeatable), ``--set COMPONENT.VARIABLE=VALUE``
    (repeatable) and ``--build-dir DIR``. :func:`open_system` reads them.
    """
    help_ssp = ("the system: an .ssp archive, an SSP folder or an .ssd file (default: the default system, "
                "built and packed into BUILD_DIR/StewartIsolation.ssp on first use; a folder whose FMUs are "
                "this project's build products is packed with them)")
    if positional:
        p.add_argument("ssp", nargs="?", metavar="SSP", help=help_ssp)
    else:
        p.add_argument("--ssp", metavar="SSP", help=help_ssp)
    p.add_argument("--variant", metavar="NAME",
                   help="one of the package's system structures: an .ssd at the root of the .ssp or folder "
                        "(`--variant native` opens native.ssd; `validate` lists them); default "
                        "SystemStructure.ssd")
    p.add_argument("--parameter-set", "-p", action="append", default=[], metavar="NAME",
                   help="apply a named parameter set of the package (passive, ladrc_100_100, ladrc_500_100, "
                        "ladrc_500_500, model_x0.2, model_x5, shock, sine_60.6) or an .ssv file, after the "
                        "SSD's bindings; repeatable, later ones win")
    p.add_argument("--set", "-s", action="append", default=[], metavar="COMPONENT.VARIABLE=VALUE",
                   help="set a parameter or input start value, applied last (e.g. controller.omega_c=100, "
                        "plant.solver.mode=nonlinear); repeatable")
    p.add_argument("--build-dir", default=str(DEFAULT_BUILD), metavar="DIR",
                   help="where FMUs are built and packages written (default: %(default)s)")


def open_system(args: argparse.Namespace):
    """Resolve ``args.ssp`` (built/packed as needed) and parse ``--set``.

    Returns
    -------
    (stewart_cosim.system.RunnableSSP, dict)
        The package to open and the ``start_values`` from ``--set``.

    Raises
    ------
    UsageError
        A ``--set`` item is not ``component.variable=value``.
    SSPError, BuildError
        As :func:`stewart_cosim.system.runnable_ssp`.
    """
    from cosim.master.parameters import parse_set_options
    from stewart_cosim.system import runnable_ssp

    try:
        start_values = parse_set_options(args.set)
    except ValueError as e:
        raise UsageError(str(e)) from None
    runnable = runnable_ssp(args.ssp, args.build_dir, variant=getattr(args, "variant", None))
    if runnable.repacked:  # on stderr: stdout may be data (params --json)
        print(f"packed {_rel(runnable.packed_from)} with the FMUs in {_rel(Path(args.build_dir) / 'fmus')} "
              f"into {_rel(runnable.path)}", file=sys.stderr, flush=True)
    return runnable, start_values


def select_components(table: dict, names: Sequence[str]) -> None:
    """Keep only the components ``names`` (``--component``) of a ``params``/``io`` table, in place;
    an unknown name is a :class:`UsageError` listing the components, with a did-you-mean."""
    comps = table["components"]
    unknown = [c for c in names if c not in comps]
    if unknown:
        hint = close_matches(unknown[0], list(comps))
        raise UsageError(f"--component {unknown[0]!r}: the system's components are {', '.join(comps)}"
                         + (f" (did you mean {hint[0]!r}?)" if hint else ""))
    if names:
        table["components"] = {c: comps[c] for c in names}


def _say(text: str = "") -> None:
    print(text, flush=True)


def _rel(path) -> str:
    """A path relative to the working directory when it lies below it."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


# --------------------------------------------------------------------------- build
def _add_build(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "build", help="build every FMU and pack the default system", formatter_class=_Formatter,
        description=textwrap.dedent("""\
            Build the three FMUs (StewartPlatform, LADRC, BaseExcitation) into OUT/fmus, skipping
            those whose sources are unchanged (pythonfmu slaves with the project's FMI binary,
            compiled here), pack ssp/ with them into OUT/StewartIsolation.ssp, and validate the
            package (SSP schemas, connections, initialization, FMPy's validation of every FMU).
            Then build the native FMUs (C only: StewartPlatformNative, LADRCNative, LADRCVendor,
            and StewartPlatformNativeME, the plant as FMI 2.0 model exchange) that the variant
            systems ssp/native*.ssd, ssp/vendor_controller.ssd and ssp/me_plant.ssd name; without
            a C compiler they are skipped with a message.

            example:
              stewart-cosim build                 # stewart-build/fmus/*.fmu, stewart-build/StewartIsolation.ssp
              stewart-cosim build --out /tmp/sc --force"""),
        epilog=EXIT_CODE_HELP)
    p.add_argument("--out", default=str(DEFAULT_BUILD), metavar="OUT", help="output folder (default: %(default)s)")
    p.add_argument("--force", action="store_true", help="rebuild every FMU even if its sources are unchanged")
    p.add_argument("--no-validate", action="store_true", help="skip the validation of the packed system")
    p.add_argument("--no-native", action="store_true", help="do not build the native FMUs")
    p.set_defaults(func=_cmd_build)
    return p


def _cmd_build(args) -> int:
    from stewart_cosim.build import build_fmu, fingerprint
    from stewart_cosim.inspection import check_system
    from stewart_cosim.system import SSP_SOURCE, pack_folder

    out = Path(args.out)
    fmu_dir = out / "fmus"
    fmus: Dict[str, Path] = {}
    for name, src in FMU_SOURCES.items():
        fmu, stamp = fmu_dir / f"{name}.fmu", fmu_dir / f".{name}.sha256"
        current = (not args.force and fmu.is_file() and stamp.is_file()
                   and stamp.read_text().strip() == fingerprint(src))
        t0 = time.perf_counter()
        fmus[name] = build_fmu(name, fmu_dir, force=args.force)
        if current:
            _say(f"up to date  {_rel(fmus[name])}")
        else:
            _say(f"built       {_rel(fmus[name])}  ({time.perf_counter() - t0:.1f} s)")
    ssp = pack_folder(SSP_SOURCE, out / PACKAGE_NAME, fmus)
    _say(f"packed      {_rel(ssp)}  (from {_rel(SSP_SOURCE)})")
    if not args.no_native:
        _build_native(fmu_dir, args.force)
    _build_kernel()
    if args.no_validate:
        return EXIT_OK
    report = check_system(ssp, out)
    return _print_report(report)


def _build_native(fmu_dir: Path, force: bool) -> None:
    from cosim.fmi.compile import CompilerNotFound
    from stewart_cosim.native_fmus import NATIVE_SOURCES, build_native_fmu

    for name in NATIVE_SOURCES:
        t0 = time.perf_counter()
        try:
            fmu = build_native_fmu(name, fmu_dir, force=force)
        except CompilerNotFound as e:
            _say(f"skipped     the native FMUs ({', '.join(NATIVE_SOURCES)}): {e}")
            return
        _say(f"native      {_rel(fmu)}  ({time.perf_counter() - t0:.1f} s)")


def _build_kernel() -> None:
    from cosim.master.kernel import build_kernel
    from cosim.fmi.compile import CompileError, CompilerNotFound

    t0 = time.perf_counter()
    try:
        lib = build_kernel()
    except (CompilerNotFound, CompileError) as e:
        _say(f"skipped     the compiled stepping kernel: {e}\n            the master steps in Python (same results)")
        return
    _say(f"kernel      {lib}  ({time.perf_counter() - t0:.1f} s)")


# --------------------------------------------------------------------------- run
class _SummaryRecorder(MemoryRecorder):
    """In-memory record of a few variables, for the summary and the plot.

    Records ``variables``, or (``None``) the first ``n_default`` outputs of the
    system, chosen when the bus layout is known.
    """

    def __init__(self, variables: Optional[Sequence[str]], n_default: int, decimation: int = 1):
        super().__init__(list(variables) if variables else None, decimation)
        self._pick_default = not variables
        self.n_default = n_default

    def attach(self, layout) -> None:
        if self._pick_default:
            self.variables = list(layout.default[:self.n_default])
        super().attach(layout)


def _add_run(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "run", help="run a system (default: the default system) and write CSV/HDF5/plot",
        formatter_class=_Formatter,
        description=textwrap.dedent(f"""\
            Co-simulate an SSP at a fixed communication step and write the results.

            Results: a CSV (default BUILD_DIR/results/run.csv; --csv FILE elsewhere, --no-csv for
            none) with a time column and the --output variables (default: every output of every
            component), every value at full precision; optionally HDF5 (--hdf5, needs h5py) and a
            plot of a few variables (--plot). Files are streamed while the run goes into NAME.partial.csv
            (NAME.partial.h5) beside the file asked for, which the run renames to NAME.csv when it
            completes: a run that fails (an error, Ctrl-C, a crash) leaves the last complete run's file
            as it was and keeps what it computed up to the failure in NAME.partial.csv, and says so.
            A progress bar shows on long runs (> ~2 s of wall time) when stderr is a terminal.

            Variables are named component.variable, as in fmus/INTERFACE.md: plant.payload.pose[1]
            (payload x [m]), controller.leg.force[3] [N], excitation.base.pose[1] [m], ... (quote
            names with brackets in shells that expand them, e.g. zsh).

            examples:
              stewart-cosim run                                   # default system, its stop time (2 s)
              stewart-cosim run stewart-build/{PACKAGE_NAME} --stop-time 1
              stewart-cosim run --parameter-set passive --stop-time 1 --plot stewart-build/results/passive.png
              stewart-cosim run --set controller.omega_c=100 --output 'plant.payload.pose[1]' \\
                  --output 'controller.leg.force[1]' --csv stewart-build/results/wc100.csv
              stewart-cosim run ssp/ --scheme jacobi --stop-time 0.5 --hdf5 stewart-build/results/jacobi.h5"""),
        epilog=EXIT_CODE_HELP)
    add_system_arguments(p)
    p.add_argument("--stop-time", "-t", type=_positive_float, metavar="T",
                   help="end time [s] (default: the SSD's DefaultExperiment stopTime, else 1)")
    p.add_argument("--step", type=_positive_float, metavar="H",
                   help="communication step [s] (default: the SSD's annotation, 0.0005 for the default system)")
    p.add_argument("--scheme", choices=("gauss-seidel", "jacobi"),
                   help="coupling scheme (default: the SSD's annotation, else gauss-seidel)")
    p.add_argument("--output", "-o", action="append", default=[], metavar="VAR",
                   help="variable to record, component.variable; repeatable (default: every output)")
    p.add_argument("--decimation", type=_positive_int, default=1, metavar="N",
                   help="record every N-th communication point (default: %(default)s)")
    p.add_argument("--csv", metavar="FILE", help="CSV file (default: BUILD_DIR/results/run.csv)")
    p.add_argument("--no-csv", action="store_true", help="write no CSV")
    p.add_argument("--hdf5", metavar="FILE", help="also stream the results to an HDF5 file (needs h5py)")
    p.add_argument("--plot", metavar="PNG",
                   help="plot the --output variables (default: the first six outputs) into an image file")
    p.add_argument("--out-of-process", action="append", default=[], metavar="COMP",
                   help="run component COMP's FMU in a child process of its own, so that its crash or exit() "
                        "ends the run with an error naming COMP and the time, the files complete up to the "
                        "last step; repeatable (needs a C compiler; see cosim/proxy.py)")
    p.add_argument("--durable", action="store_true",
                   help="hand every row of the CSV/HDF5 files to the OS as soon as its step completes, so a "
                        "crash of this process keeps every completed row (free for CSV; costly for HDF5, "
                        "see benchmarks/README.md); the rows go to NAME.partial.csv as without --durable, "
                        "renamed when the run completes, so after a crash they are there")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="show a progress bar (default: on for runs longer than ~2 s when stderr is a terminal)")
    p.add_argument("--tolerance", type=_positive_float, metavar="TOL",
                   help="tolerance passed to every co-simulation FMU's fmi2SetupExperiment (default: each FMU's "
                        "own DefaultExperiment tolerance, as fmpy passes it)")
    p.add_argument("--loops", choices=("iterate", "delay"), default="iterate",
                   help="algebraic loops (rings of connections through outputs with direct feedthrough): solve "
                        "each at every communication point by iteration (default), or leave them broken by the "
                        "stepping order, each value one step late (cosim/master/loops.py)")
    p.add_argument("--loop-tolerance", type=_positive_float, default=1e-10, metavar="RTOL",
                   help="relative tolerance of an algebraic loop's residual (default: %(default)g)")
    p.add_argument("--strict", action="store_true",
                   help="refuse unconnected inputs that have no value set and SSD parameter names that match "
                        "no variable (default: report them and go on; the default system leaves "
                        "plant.payload.wrench and controller.reference unconnected on purpose)")
    p.add_argument("--model-exchange", action="append", default=[], metavar="COMP[:KEY=VALUE,...]",
                   help="integrate component COMP as FMI 2.0 model exchange (its FMU must offer it), with "
                        "settings solver=fixed-step|cvode, substeps=N, rtol=X, event_tolerance=S, max_events=N; "
                        "over the SSD's annotation; repeatable (cosim.fmi.fmi2_me)")
    p.add_argument("--verbose", "-v", action="store_true", help="list warnings and the FMUs' log messages")
    p.set_defaults(func=_cmd_run)
    return p


SUMMARY_VARIABLES = 6
PROBE_STEPS = 200
PROGRESS_AFTER_S = 2.0


def _model_exchange_option(specs):
    """``["plant:solver=cvode,substeps=4", "ball"]`` -> ``{"plant": {...}, "ball": True}``."""
    out = {}
    for spec in specs:
        comp, _, rest = spec.partition(":")
        if not comp:
            raise CosimError(f"--model-exchange {spec!r}: give a component name, e.g. plant:solver=cvode")
        settings = {}
        for item in filter(None, rest.split(",")):
            key, eq, value = item.partition("=")
            if not eq:
                raise CosimError(f"--model-exchange {spec!r}: {item!r} is not KEY=VALUE (e.g. solver=cvode)")
            settings[key.strip()] = value.strip()
        out[comp] = settings or True
    return out or None


def _cmd_run(args) -> int:
    from cosim.master.simulation import Simulation
    from cosim.master.recording import CSVRecorder, HDF5Recorder

    runnable, start_values = open_system(args)
    build_dir = Path(args.build_dir)
    csv_path = None if args.no_csv else Path(args.csv) if args.csv else build_dir / "results" / "run.csv"
    outputs = args.output or None
    recorders = []
    finals: Dict[int, Path] = {}  # id(recorder) -> the file it becomes when the run completes
    if csv_path is not None:
        recorders.append(CSVRecorder(partial_path(csv_path), outputs, args.decimation, durable=args.durable))
        finals[id(recorders[-1])] = csv_path
    if args.hdf5:
        try:
            recorders.append(HDF5Recorder(partial_path(args.hdf5), outputs, args.decimation, durable=args.durable))
            finals[id(recorders[-1])] = Path(args.hdf5)
        except ImportError as e:
            raise CosimError(f"--hdf5 needs h5py: {e}; install it with `pip install h5py` "
                             "(or `pip install stewart-cosim[hdf5]`), or use --csv") from None
    summary = _SummaryRecorder(outputs, SUMMARY_VARIABLES, args.decimation)
    recorders.append(summary)

    sim = Simulation(runnable.path, ssd_name=runnable.ssd_name, step_size=args.step, scheme=args.scheme,
                     stop_time=args.stop_time, parameter_set=args.parameter_set or None,
                     start_values=start_values, output=outputs, recorders=recorders, record=False,
                     strict=args.strict, out_of_process=args.out_of_process or None,
                     model_exchange=_model_exchange_option(args.model_exchange), tolerance=args.tolerance,
                     algebraic_loops=args.loops, loop_tolerance=args.loop_tolerance)
    stop = args.stop_time if args.stop_time is not None else (sim.stop_time if sim.stop_time is not None else 1.0)
    try:
        sim._check_on_grid(stop, "the stop time")
    except ValueError as e:
        sim.close()
        raise UsageError(str(e).replace("Give one of them", "Give one of them (--stop-time)")
                         .replace("or a step", "or a step (--step)")) from None
    comps = ", ".join(f"{c.name} ({Path(c.source).name})" for c in sim.structure.system.components)
    _say(f"system      {_rel(runnable.path)}{'  [' + runnable.ssd_name + ']' if runnable.ssd_name else ''}: "
         f"{comps}")
    order = " -> ".join(sim.order) if sim.scheme == "gauss-seidel" else ", ".join(sim.order) + " (all at once)"
    _say(f"experiment  t = {sim.start_time:g} .. {stop:g} s, h = {sim.step_size:g} s "
         f"({1.0 / sim.step_size:g} Hz; {sim.step_size_source}), {sim.scheme}: {order}")
    if args.parameter_set or start_values:
        _say("parameters  " + ", ".join([f"set {s}" for s in args.parameter_set]
                                        + [f"{k}={v}" for k, v in start_values.items()]))
    for loop in sim.loops:
        _say(f"loop        {loop}: " + ("solved by iteration at every communication point" if args.loops == "iterate"
                                        else "broken by a one-step delay (--loops delay)"))
    _print_warnings(sim.warnings, args.verbose)

    t_init = t_steps = 0.0
    try:
        try:
            t0 = time.perf_counter()
            sim.initialize()
            t_init = time.perf_counter() - t0
            n_total = sim.steps_until(stop)
            t0 = time.perf_counter()
            probe = min(n_total, PROBE_STEPS)
            sim.advance(probe, progress=False)
            remaining = n_total - probe
            per_step = (time.perf_counter() - t0) / max(probe, 1)
            show = args.progress if args.progress is not None else (
                sys.stderr.isatty() and per_step * remaining > PROGRESS_AFTER_S)
            sim.advance(remaining, progress=show)
            t_steps = time.perf_counter() - t0
        except BaseException:
            t_steps = time.perf_counter() - t0
            sim.close()  # the files complete up to the failure
            args.after_error = _report_partial(sim, summary, recorders, finals, args)
            raise
    finally:
        sim.close()
    for r in recorders:  # the run is complete: its files take the names asked for
        if id(r) in finals and r.layout is not None:
            os.replace(r.path, finals[id(r)])
            r.path = finals[id(r)]
    n = sim.step_index
    if sim.terminated_by is not None:
        _say(f"stopped     {sim.terminated_by}: the run ends there, every row up to it kept")
    last = "" if sim.terminated_by is None or sim.terminated_by.time == sim.time else \
        f", and the last row at t = {sim.terminated_by.time:g} s"
    _say(f"done        {n} steps to t = {sim.time:g} s{last} in {t_steps:.2f} s wall "
         f"({1e6 * t_steps / max(n, 1):.0f} us/step; initialization {t_init:.2f} s)")
    for loop, st in zip(sim.loops, sim.loop_statistics):
        _say(f"loop        {', '.join(loop.components)}: {st.points} points, {st.iterations} iterations "
             f"(at most {st.max_iterations} at one), {st.evaluations} evaluations, Newton at {st.newton_points}; "
             f"largest residual {st.max_residual:.3g}")
    _print_final_values(summary)
    _report_files(recorders)
    if args.plot:
        _plot(summary.result(), summary, Path(args.plot), sim)
        _say(f"plot        {_rel(args.plot)}")
    return EXIT_OK


def _group_names(names: Sequence[str]) -> List[str]:
    """``["a.x[1]", "a.x[2]", "a.x[3]", "b"]`` -> ``["a.x[1..3]", "b"]`` (runs of consecutive indices)."""
    out: List[str] = []
    base, first, last = None, 0, 0

    def close():
        if base is not None:
            out.append(f"{base}[{first}]" if first == last else f"{base}[{first}..{last}]")

    for n in names:
        m = re.fullmatch(r"(.*)\[(\d+)\]", n)
        if m and m.group(1) == base and int(m.group(2)) == last + 1:
            last += 1
            continue
        close()
        if m:
            base, first, last = m.group(1), int(m.group(2)), int(m.group(2))
        else:
            base = None
            out.append(n)
    close()
    return out


def _condense(notes: Sequence[str], verbose: bool = False) -> List[str]:
    """Notes with the "input ... is not connected" ones folded into one line (unless ``verbose``)."""
    loose = [w for w in notes if w.startswith("input ") and "is not connected" in w]
    other = [w for w in notes if w not in loose]
    if verbose or len(loose) < 2:
        return list(notes)
    names = _group_names([w.split()[1] for w in loose])
    return [f"{len(loose)} inputs are not connected and keep their start values: {', '.join(names)} "
            "(--strict refuses this)"] + other


def _print_warnings(warnings: Sequence[str], verbose: bool) -> None:
    for w in _condense(warnings, verbose):
        _say(f"note        {w}")


def _print_final_values(rec) -> None:
    res = rec.result()
    if len(res) == 0 or not rec.names:
        return
    units = {n: rec.layout.units[rec.layout.index(n)] or "" for n in rec.names}
    width = max(len(n) for n in rec.names)
    w_unit = max(len(u) for u in units.values())
    _say(f"final values (t = {res['time'][-1]:g} s; max |x| over the run):")
    for n in rec.names:
        col = res[n].astype(float)
        _say(f"  {n:<{width}}  {col[-1]: .6e} {units[n]:<{w_unit}}   max {np.max(np.abs(col)):.6e} {units[n]}")


def _report_files(recorders) -> None:
    from cosim.master.recording import CSVRecorder, HDF5Recorder

    for r in recorders:
        if isinstance(r, (CSVRecorder, HDF5Recorder)) and r.layout is not None:
            kind = "csv" if isinstance(r, CSVRecorder) else "hdf5"
            _say(f"{kind:<11} {_rel(r.path)}  ({r.rows_written} rows x {1 + len(r.names)} columns)")


def partial_path(path) -> Path:
    """Where a run streams the file ``path`` until it completes: ``run.csv`` -> ``run.partial.csv``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.partial{path.suffix}")


def _report_partial(sim, summary, recorders, finals: Dict[int, Path], args) -> List[str]:
    """After a failed run: what was kept, and where (lines for stderr, printed after the error).

    The CSV and HDF5 recorders stream into ``NAME.partial.csv`` while the run goes; the
    master flushes and closes them on an error or Ctrl-C, so each holds every row up to
    the failure. It stays under that name: ``NAME.csv``, from the last complete run, is
    left as it was. The count is the file's own (row i is communication point
    ``i * decimation``, the start row included), so it is the number of rows in it.
    """
    lines: List[str] = []
    for r in recorders:
        if id(r) not in finals or r.layout is None:
            continue
        final = finals[id(r)]
        kept = (f"{_rel(final)}, from the last complete run, is left as it was" if final.exists()
                else f"no {_rel(final)} was written")
        if r.rows_written == 0:
            r.path.unlink(missing_ok=True)
            lines.append(f"partial results: nothing was recorded before the error ({kept})")
            continue
        t_last = sim.time_of((r.rows_written - 1) * r.decimation)
        rows = f"{r.rows_written} row" + ("s" if r.rows_written != 1 else "")
        lines.append(f"partial results: {rows}, t = {sim.start_time:g} .. {t_last:g} s, written to "
                     f"{_rel(r.path)} ({kept})")
    if not lines:
        n = len(summary) if summary.layout is not None else 0
        lines.append(f"partial results: {n} rows recorded, no file written (--no-csv)" if n
                     else "partial results: nothing was recorded before the error")
    res = summary.result() if summary.layout is not None else None
    if args.plot and res is not None and len(res):
        try:
            _plot(res, summary, Path(args.plot), sim)
            lines.append(f"  plotted to {_rel(args.plot)}")
        except Exception as e:  # the run's error matters more than the plot's
            lines.append(f"  (plot failed: {e})")
    return lines


def _plot(res: np.ndarray, rec, path: Path, sim) -> None:
    """The recorded variables over time, one panel per component and unit (:mod:`stewart_cosim.plotting`)."""
    from stewart_cosim.plotting import plot_signals

    units = {n: rec.layout.units[rec.layout.index(n)] or "" for n in rec.names}
    plot_signals(res, list(rec.names), units, path,
                 title=f"{sim.structure.system.name}: {sim.scheme}, h = {sim.step_size:g} s")


# --------------------------------------------------------------------------- validate
def _add_validate(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "validate", help="validate SSPs and FMUs without running them", formatter_class=_Formatter,
        description=textwrap.dedent("""\
            Check systems and FMUs without stepping them; print every problem found.

            An .fmu: FMPy's validation of its model description, and a binary for this platform.
            An SSP (.ssp archive, SSP folder or .ssd file): the SSD and every SSV against the SSP 1.0
            schemas, the package's references (component and binding sources, connection ends), the
            master's connection checks (causality, type, unit, one source per input) and parameter
            bindings, initialization of every FMU with its parameters (no step; --no-init skips it),
            and FMPy's validation of every FMU inside. A folder whose FMUs are this project's build
            products is validated as `run` would run it: packed with the built FMUs.

            Exit status 1 if any problem was found, 0 if everything is clean.

            examples:
              stewart-cosim validate stewart-build/StewartIsolation.ssp
              stewart-cosim validate ssp/ stewart-build/fmus/*.fmu
              stewart-cosim validate my_variant.ssd --strict"""),
        epilog=EXIT_CODE_HELP)
    p.add_argument("paths", nargs="+", metavar="SSP|FMU", help=".ssp, SSP folder, .ssd or .fmu files")
    p.add_argument("--strict", action="store_true",
                   help="count unconnected inputs without a set value and unmatched SSD parameter names "
                        "as problems")
    p.add_argument("--no-init", dest="initialize", action="store_false",
                   help="do not instantiate and initialize the FMUs")
    p.add_argument("--build-dir", default=str(DEFAULT_BUILD), metavar="DIR",
                   help="where FMUs are built for folders without them (default: %(default)s)")
    p.add_argument("--variant", metavar="NAME",
                   help="validate this system structure of each package (an .ssd at its root; default: "
                        "SystemStructure.ssd; the report lists the package's variants)")
    p.add_argument("--quiet", "-q", action="store_true", help="print only problems and the verdict")
    p.set_defaults(func=_cmd_validate)
    return p


def _print_report(report, quiet: bool = False) -> int:
    _say(f"{report.target}:")
    if not quiet:
        for c in report.checked:
            _say(f"  checked  {c}")
        for n in _condense(report.notes):
            _say(f"  note     {n}")
    for p in report.problems:
        _say(textwrap.indent(p, "           ").replace("           ", "  PROBLEM  ", 1))
    if report.ok:
        _say(f"OK: {report.target}: {len(report.checked)} checks, no problems")
        return EXIT_OK
    _say(f"FAILED: {report.target}: {len(report.problems)} problem(s)")
    return EXIT_PROBLEMS


def _cmd_validate(args) -> int:
    from stewart_cosim.inspection import check_path

    failed = 0
    for path in args.paths:
        report = check_path(path, args.build_dir, strict=args.strict, initialize=args.initialize,
                            variant=args.variant)
        failed += _print_report(report, args.quiet) != EXIT_OK
    if len(args.paths) > 1:
        _say(f"{'OK' if not failed else 'FAILED'}: {len(args.paths) - failed} of {len(args.paths)} valid")
    return EXIT_PROBLEMS if failed else EXIT_OK


# --------------------------------------------------------------------------- params
def _add_params(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "params", help="list every parameter with value, unit and source", formatter_class=_Formatter,
        description=textwrap.dedent("""\
            List every parameter of every component of a system (default: the default system), with
            its value, unit and where the value comes from: the FMU's start value, a parameter set
            bound in the SSD (resources/plant.ssv, ...), a named set given with --parameter-set, or
            --set. Read from the model descriptions and the SSD; nothing is simulated.

            The plant's parameters include every joint coordinate, geometry.base_joint[i,j] and
            geometry.payload_joint[i,j] (i = leg 1..6, j = x, y, z, in m); the controller's, its
            tuning (omega_o, omega_c, ...) and its own plant model (model.*); the excitation's, the
            base motion.

            examples:
              stewart-cosim params
              stewart-cosim params --component controller --parameter-set ladrc_100_100
              stewart-cosim params --json > stewart-build/params.json
              stewart-cosim params stewart-build/StewartIsolation.ssp --set excitation.amplitude=1e-3"""),
        epilog=EXIT_CODE_HELP)
    add_system_arguments(p)
    p.add_argument("--ssp", dest="ssp_option", metavar="SSP",
                   help="deprecated (goes in 0.4): give the system as the first argument, as every command takes it")
    p.add_argument("--json", action="store_true",
                   help='machine-readable output: {"system": {...}, "components": {"plant": '
                        '{"geometry.base_joint[1,1]": {"value": ..., "unit": "m", "source": '
                        '"resources/plant.ssv", ...}, ...}, ...}}')
    p.add_argument("--component", "-c", action="append", default=[], metavar="NAME",
                   help="only this component (repeatable)")
    p.set_defaults(func=_cmd_params)
    return p


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _cmd_params(args) -> int:
    from stewart_cosim.inspection import parameter_table

    if args.ssp_option is not None:
        if args.ssp is not None:
            raise UsageError(f"the system is given twice, {args.ssp!r} and --ssp {args.ssp_option!r}: give it "
                             "once, as the first argument")
        print(f"{PROG} params: note: --ssp is deprecated and goes in 0.4; give the system as the first argument: "
              f"{PROG} params {args.ssp_option}", file=sys.stderr)
        args.ssp = args.ssp_option
    runnable, start_values = open_system(args)
    table = parameter_table(runnable.path, parameter_set=args.parameter_set or None, start_values=start_values,
                            ssd_name=runnable.ssd_name)
    select_components(table, args.component)
    if args.json:
        print(json.dumps(table, indent=2))
        return EXIT_OK
    system = table["system"]
    _say(f"system {system['name']} ({_rel(system['ssp'])}): h = {system['step_size']} s, {system['scheme']}, "
         f"t = {system['start_time']} .. {system['stop_time']} s")
    for comp, entries in table["components"].items():
        _say()
        _say(f"{comp} ({system['components'][comp]}): {len(entries)} parameters")
        if not entries:
            continue
        w_name = max(len(n) for n in entries)
        w_val = max(len(_fmt(e["value"])) for e in entries.values())
        w_unit = max(len(e["unit"] or "") for e in entries.values())
        for n, e in entries.items():
            _say(f"  {n:<{w_name}}  {_fmt(e['value']):>{w_val}}  {e['unit'] or '':<{w_unit}}  {e['source']}")
    return EXIT_OK


# --------------------------------------------------------------------------- main
# --------------------------------------------------------------------------- target-env
def _add_target_env(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "target-env", help="prepare a Python for the FMUs on a machine that runs them from a non-Python host",
        formatter_class=_Formatter,
        description=textwrap.dedent("""\
            Prepare the Python that the FMUs start in a host without Python (a C or C++ tool):
            create a virtual environment in DIR from --python (default: this interpreter), install
            the FMUs' run-time packages (numpy, scipy) into it, and point the given FMUs at it
            (their resources/pyfmu.cfg). FMUs not given can use it through the environment variable
            STEWART_COSIM_PYTHON=DIR/bin/python. The Python needs a shared libpython (python.org
            and pyenv builds with --enable-shared, Debian's libpython3.X package).

            examples:
              stewart-cosim target-env /opt/stewart-python --fmu stewart-build/fmus/*.fmu
              stewart-cosim target-env ~/fmu-python --python /usr/bin/python3.11"""),
        epilog=EXIT_CODE_HELP)
    p.add_argument("dir", metavar="DIR", help="folder of the virtual environment (created if missing)")
    p.add_argument("--python", default=sys.executable, help="interpreter to base it on (default: %(default)s)")
    p.add_argument("--fmu", nargs="*", default=[], metavar="FMU", help="FMUs to point at DIR/bin/python")
    p.set_defaults(func=_cmd_target_env)
    return p


def _cmd_target_env(args) -> int:
    import subprocess

    from stewart_cosim.build import RUNTIME_REQUIREMENTS, python_record, retarget_fmu

    target = Path(args.dir).resolve()
    exe = target / ("Scripts/python.exe" if sys.platform == "win32" else "bin/python")
    if not exe.exists():
        _say(f"creating {target} from {args.python}")
        done = subprocess.run([args.python, "-m", "venv", str(target)], capture_output=True, text=True)
        if done.returncode != 0:
            raise UsageError(f"cannot create a venv in {target} with {args.python}: {done.stderr.strip()[-800:]}")
    _say(f"installing {', '.join(RUNTIME_REQUIREMENTS)} into {target}")
    done = subprocess.run([str(exe), "-m", "pip", "install", "--quiet", *RUNTIME_REQUIREMENTS],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise UsageError(f"pip could not install {', '.join(RUNTIME_REQUIREMENTS)} into {target}:\n"
                         f"{done.stderr.strip()[-1500:]}")
    record = python_record(exe)
    if not record.get("python.libpython"):
        raise UsageError(f"{args.python} has no shared libpython, so a host without Python cannot load it; "
                         "use a Python built with --enable-shared (or install Debian's libpython3.X)")
    for fmu in args.fmu:
        retarget_fmu(fmu, exe)
        _say(f"retargeted  {_rel(fmu)}")
    _say(f"ready: {exe} (Python {record['python.version']}, {record['python.libpython']})")
    _say(f"for other FMUs built by stewart-cosim: export STEWART_COSIM_PYTHON={exe}")
    return EXIT_OK


COMMANDS.extend([_add_build, _add_run, _add_validate, _add_params, _add_target_env])


def _exit_code(error: BaseException) -> Tuple[int, str, str]:
    for cls, code, what, todo in EXIT_CODES:
        if isinstance(error, cls):
            return code, what, todo
    return 9, "the command failed", "See the message above."


_LOGGERS = ("cosim", "cosim.fmu", "distributed")


def _configure_logging(verbose: bool) -> Callable[[], None]:
    """Route warnings to stderr; show the FMUs' log lines as they come only with ``-v``.

    The FMUs' log lines are part of :class:`~cosim.errors.FMICallError`'s message
    already. Returns a function that restores the previous configuration (so that
    :func:`main` called in a process, e.g. by tests, leaves logging as it was).
    """
    root = logging.getLogger()
    saved = {name: logging.getLogger(name).level for name in _LOGGERS}
    handler = None
    if not root.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter(f"{PROG}: %(levelname)s: %(name)s: %(message)s"))
        root.addHandler(handler)
    logging.getLogger("cosim").setLevel(logging.INFO if verbose else logging.WARNING)
    logging.getLogger("distributed").setLevel(logging.INFO if verbose else logging.WARNING)
    logging.getLogger("cosim.fmu").setLevel(logging.INFO if verbose else logging.CRITICAL + 1)
    # Dask sets the level of its "distributed" loggers when it is imported (later, and in every
    # worker process): its configuration, read from the environment, is the one place to say it
    dask_key = "DASK_LOGGING__DISTRIBUTED"
    set_dask = not verbose and dask_key not in os.environ
    if set_dask:
        os.environ[dask_key] = "warning"

    def restore() -> None:
        for name, level in saved.items():
            logging.getLogger(name).setLevel(level)
        if handler is not None:
            root.removeHandler(handler)
        if set_dask:
            os.environ.pop(dask_key, None)

    return restore


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the ``stewart-cosim`` command line; return the exit code.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code (see :data:`EXIT_CODES` and ``stewart-cosim --help``).
    """
    return _main(list(sys.argv[1:] if argv is None else argv))


def _print_after_error(args) -> None:
    """What a handler said should follow its error (``args.after_error``: where partial results are)."""
    for line in getattr(args, "after_error", None) or ():
        print(line, file=sys.stderr)


def _main(argv: List[str]) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, usage errors
        return int(e.code or 0) if not isinstance(e.code, str) else EXIT_USAGE
    if getattr(args, "func", None) is None:
        parser.print_help()
        return EXIT_USAGE
    restore_logging = _configure_logging(getattr(args, "verbose", False))
    try:
        return int(args.func(args))
    except UsageError as e:
        print(f"{PROG} {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        _print_after_error(args)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # stdout closed early (| head): stop quietly, as a C tool killed by SIGPIPE
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except (CosimError, BuildError) as e:
        code, what, todo = _exit_code(e)
        message = str(e)
        if isinstance(e, FMICallError):
            todo = ""  # its message ends with what to do
            message = e.describe(result_hint=False)  # where the results are is said below, not .result
        print(f"{PROG} {args.command}: error: {what} ({type(e).__name__}, exit code {code}):", file=sys.stderr)
        print(textwrap.indent(message, "  "), file=sys.stderr)
        if todo:
            print(textwrap.indent(textwrap.fill(todo, 96), "  "), file=sys.stderr)
        _print_after_error(args)
        return code
    finally:
        restore_logging()


if __name__ == "__main__":  # python -m stewart_cosim.cli
    sys.exit(main())
