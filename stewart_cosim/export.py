"""Subcommand ``export`` of ``stewart-cosim``: a system as one FMI 2.0 co-simulation FMU.

The system is resolved as ``run`` resolves it (:func:`stewart_cosim.cli.open_system`: the
default system, an ``.ssp``, an SSP folder or an ``.ssd``, packed with this project's built FMUs
where needed; ``--variant``, ``--parameter-set``, ``--set``) and written by
:func:`cosim.master.container.export_fmu`: the container runs the components as our master does,
with its compiled loop, so it gives the master's numbers in any FMI 2.0 importer. Its
components must be compiled C FMUs (``ssp/native.ssd``, the all-native system, is one such
system; the default system's Python FMUs are refused, naming them).
"""
from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

__all__ = ["add_parser", "export_system"]


def export_system(args: argparse.Namespace):
    """Resolve the system of ``args`` and export it to ``args.fmu``; the :class:`~cosim.master.container.ExportReport`."""
    from cosim.master.container import export_fmu
    from stewart_cosim.cli import open_system

    runnable, start_values = open_system(args)
    return export_fmu(runnable.path, args.fmu, ssd_name=runnable.ssd_name, parameter_set=args.parameter_set or None,
                      start_values=start_values, step_size=args.step, scheme=args.scheme,
                      stop_time=args.stop_time, algebraic_loops=args.loops,
                      build_dir=Path(args.build_dir) / "export")


def _cmd_export(args) -> int:
    from cosim.fmi.check import check_fmu
    from stewart_cosim.cli import _rel, _say

    report = export_system(args)
    _say(f"wrote {_rel(report.path)}: FMI 2.0 co-simulation, model identifier {report.model_identifier}, "
         f"GUID {report.guid}")
    _say(f"  components: {', '.join(report.components)} ({report.scheme}, order {' -> '.join(report.order)}, "
         f"step {report.step_size!r} s; doStep takes any whole multiple of it)")
    _say(f"  variables: {len(report.inputs)} inputs, {len(report.outputs)} outputs, "
         f"{len(report.parameters)} parameters")
    if args.verbose:
        for label, names in (("inputs", report.inputs), ("outputs", report.outputs),
                             ("parameters", report.parameters)):
            _say(f"  {label}: {', '.join(names) or '-'}")
    for note in report.notes:
        print(f"note: {note}", file=sys.stderr)
    if args.check:
        problems = check_fmu(report.path)
        for p in problems:
            print(f"problem: {p}", file=sys.stderr)
        if problems:
            return 1
        _say("  validation (fmpy.validation.validate_fmu and the binary): no problem")
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``export`` to the ``stewart-cosim`` subcommands."""
    from stewart_cosim.cli import EXIT_CODE_HELP, _Formatter, _positive_float, add_system_arguments

    p = subparsers.add_parser(
        "export", help="write a system (of compiled C FMUs) as one FMI 2.0 co-simulation FMU",
        formatter_class=_Formatter,
        description=textwrap.dedent("""\
            Write the system as one FMI 2.0 co-simulation FMU: the components' FMUs inside (under
            resources/), and a compiled container that runs them with this master's loop, so that
            Simulink, Dymola, fmpy or libcosim get our master's numbers (bit for bit when stepped
            at the system's step or a whole multiple of it; other steps are refused).

            Its variables: every unconnected input and every output of every component, and the
            components' parameters, named component.variable, with their units and descriptions;
            the start values are the values the system sets (the SSD's bindings, --parameter-set,
            --set). Its DefaultExperiment is the system's.

            The components must be compiled C FMUs (FMI 2.0 co-simulation with a binary for this
            platform); a Python FMU, an FMI 3.0 or a model-exchange component is refused, named.

            examples:
              stewart-cosim export ssp/native.ssd --fmu stewart-build/StewartLoop.fmu
              stewart-cosim export ssp/ --variant native -p ladrc_500_500 --fmu stewart-build/loop_500.fmu --check"""),
        epilog=EXIT_CODE_HELP)
    add_system_arguments(p)
    p.add_argument("--fmu", required=True, type=Path, metavar="OUT.fmu", help="the FMU to write")
    p.add_argument("--step", type=_positive_float, metavar="H",
                   help="the inner communication step [s] (default: the system's)")
    p.add_argument("--scheme", choices=("gauss-seidel", "jacobi"),
                   help="coupling scheme inside (default: the system's, else gauss-seidel)")
    p.add_argument("--stop-time", "-t", type=_positive_float, metavar="T",
                   help="the DefaultExperiment's stop time [s] (default: the system's)")
    p.add_argument("--loops", choices=("iterate", "delay"), default="iterate",
                   help="algebraic loops: the container does not iterate, so a system with loops is refused "
                        "unless 'delay' (each value one step late, as `run --loops delay`)")
    p.add_argument("--check", action="store_true",
                   help="validate the FMU written (fmpy.validation.validate_fmu and the binary); exit 1 on a problem")
    p.add_argument("--verbose", "-v", action="store_true", help="list the FMU's variables")
    p.set_defaults(func=_cmd_export)
    return p
