"""Subcommands ``reproduce``, ``frf`` and ``regress`` of ``stewart-cosim`` (registered in :mod:`stewart_cosim.cli`)."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["add_reproduce", "add_frf", "add_regress"]


def _cluster_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, metavar="N",
                   help="Dask LocalCluster with N process workers (default: one per core)")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="a running Dask scheduler, e.g. tcp://host:8786; the system is sent to its workers, which "
                        "need stewart-cosim (this version) and this platform (see README.md, 'On a cluster')")
    g.add_argument("--serial", action="store_true", help="run everything in this process")


def _cluster(args):
    if args.serial:
        return None
    if args.scheduler:
        return args.scheduler
    return args.workers if args.workers else "local"


def _system(args):
    """The system to run, read once here: a broken package is reported now, as one message, before
    any Dask worker opens it (and logs the failure of every point with a traceback)."""
    from stewart_cosim.cli import open_system
    from cosim.ssp import read_ssd

    runnable, start_values = open_system(args)
    read_ssd(runnable.path, runnable.ssd_name)
    if runnable.ssd_name is not None and runnable.path.is_file() and runnable.path.suffix.lower() == ".ssp":
        runnable = _as_default_structure(runnable, Path(args.build_dir))
    return runnable, start_values


def _as_default_structure(runnable, build_dir: Path):
    """An archive's variant (``--variant`` with an ``.ssp``) repacked as the package's
    ``SystemStructure.ssd``: the experiments (and their Dask workers) open a package by its path
    alone, so the variant must be what the path opens."""
    import dataclasses
    import tempfile
    import zipfile

    from cosim.ssp import pack_folder

    name = f"{runnable.path.stem}_{Path(runnable.ssd_name).stem}.ssp"
    with tempfile.TemporaryDirectory(prefix="variant_") as tmp:
        with zipfile.ZipFile(runnable.path) as z:
            z.extractall(tmp)
        out = pack_folder(Path(tmp), build_dir / name, {}, runnable.ssd_name)
    return dataclasses.replace(runnable, path=out, ssd_name=None)


# --------------------------------------------------------------------------- reproduce
def add_reproduce(sub) -> argparse.ArgumentParser:
    from stewart_cosim.cli import add_system_arguments

    p = sub.add_parser(
        "reproduce", help="reproduce the paper's Figs. 6-9 through the co-simulation, with a report",
        description=("Re-create every result of the paper's section 4 by co-simulating the FMUs: the Fig. 6 "
                     "transmissibilities (stepped sine, checked against the analytic discrete loop), the Fig. 7 sine "
                     "and Fig. 8 shock responses (with a study of the pulse's edge model), the Fig. 9 model errors "
                     "with stability, and the stability boundary. --set plant.NAME=VALUE (or controller.model.NAME) "
                     "changes the plant (or the controller's model of it) in every run, and the analytic predictions "
                     "and the report's numbers with it. Writes DIR/report.md (the table 'paper's claim | "
                     "our result | agrees? | why not'), DIR/results.json and DIR/fig6.png ... fig9.png. Uses both "
                     "cores by default (Dask)."),
        epilog="example:\n  stewart-cosim reproduce --out results\n  stewart-cosim reproduce --out quick --points 9 --serial",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_system_arguments(p)
    p.add_argument("--out", default="results", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument("--points", type=int, default=31, metavar="N",
                   help="stepped-sine frequencies per curve, log-spaced 1-1000 rad/s (default: %(default)s)")
    p.add_argument("--no-nonlinear-check", action="store_true",
                   help="skip re-running the closed-loop Figs. 7 and 8 with the nonlinear plant")
    p.add_argument("--no-6x6", dest="no_six_by_six", action="store_true",
                   help="skip the co-simulated 6 x 6 transmissibility (24 multisine runs)")
    p.add_argument("--no-mujoco", action="store_true",
                   help="skip the independent MuJoCo transmissibility check (it runs where mujoco is installed)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _cluster_arguments(p)
    p.set_defaults(func=_reproduce)
    return p


def _reproduce(args) -> int:
    from stewart_cosim.experiments.reproduce import Settings, reproduce

    from stewart_cosim.experiments.reproduce import START_VALUE_PREFIXES

    if args.parameter_set:
        print("note: reproduce runs the paper's parameter sets; --parameter-set is not applied", file=sys.stderr)
    t0 = time.perf_counter()
    runnable, start_values = _system(args)
    bad = sorted(n for n in start_values if not n.startswith(START_VALUE_PREFIXES))
    if bad:
        print(f"error: reproduce --set takes the plant's parameters and the controller's model "
              f"({', '.join(p + '*' for p in START_VALUE_PREFIXES)}), not {', '.join(bad)}: the tunings, "
              "excitations and model errors are the paper's parameter sets", file=sys.stderr)
        return 2
    prelude = {"build (if needed) and pack FMUs": time.perf_counter() - t0}
    res = reproduce(args.out, runnable.path, Settings(points=args.points, cluster=_cluster(args),
                                                     nonlinear_check=not args.no_nonlinear_check,
                                                     mujoco=not args.no_mujoco,
                                                     six_by_six=not args.no_six_by_six,
                                                     progress=not args.no_progress and sys.stderr.isatty(),
                                                     prelude_timing=prelude, start_values=start_values))
    out = Path(args.out)
    print("paper's claim | our result | agrees?")
    for r in res["claims"]:
        print(f"- {r['claim']}: {r['agrees']}")
    print("\nwhere the time went:")
    for k, v in res["timing_s"].items():
        print(f"  {k:45s} {v:7.1f} s")
    print(f"\nwrote {out / 'report.md'}, {out / 'results.json'} and the figures ({time.perf_counter() - t0:.0f} s)")
    return 0


# --------------------------------------------------------------------------- frf
def _floats(text):
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of numbers") from None


def add_frf(sub) -> argparse.ArgumentParser:
    from stewart_cosim.cli import add_system_arguments

    p = sub.add_parser(
        "frf", help="measure a frequency response between any two variables",
        description=("Measure the frequency response OUT/IN of a system by co-simulation. stepped-sine: one run per "
                     "frequency; the source component's signal, frequency and amplitude parameters are set per point, "
                     "each run goes on until the fundamental stops moving (the settling follows the system's slowest "
                     "decay); runs go to Dask workers. broadband: one run with a periodic random multisine, H1 "
                     "estimate with coherence."),
        epilog=("examples:\n"
                "  stewart-cosim frf --in excitation.base.pose[1] --out plant.payload.pose[1] -p passive --json passive.json\n"
                "  stewart-cosim frf --in excitation.base.pose[3] --out plant.payload.pose[3] --axis 3 "
                "--set controller.omega_c=200 --w 10,60,100,300\n"
                "  stewart-cosim frf --in excitation.base.pose[1] --out plant.payload.pose[1] --method broadband"),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_system_arguments(p)
    p.add_argument("--in", dest="input", required=True, metavar="VAR", help="input variable, component.variable")
    p.add_argument("--out", dest="output", required=True, metavar="VAR", help="output variable, component.variable")
    p.add_argument("--w", type=_floats, metavar="W1,W2,...", help="angular frequencies [rad/s]")
    p.add_argument("--points", type=int, default=21, help="log-spaced points if --w is not given (default: %(default)s)")
    p.add_argument("--w-min", type=float, default=1.0, help="[rad/s] (default: %(default)s)")
    p.add_argument("--w-max", type=float, default=1000.0, help="[rad/s] (default: %(default)s)")
    p.add_argument("--method", choices=("stepped-sine", "broadband"), default="stepped-sine")
    p.add_argument("--source", default="excitation", help="the source component (default: %(default)s)")
    p.add_argument("--axis", type=int, help="the source's axis parameter (default: as in the system)")
    p.add_argument("--amplitude", type=float, default=1e-5,
                   help="sine amplitude, or multisine RMS (default: %(default)s; keep it small for a linear response)")
    p.add_argument("--scheme", choices=("gauss-seidel", "jacobi"))
    p.add_argument("--json", metavar="FILE", help="write the response (and each point's details) as JSON")
    p.add_argument("--csv", metavar="FILE", help="write w, magnitude [dB], phase [deg] as CSV")
    p.add_argument("--plot", metavar="PNG", help="plot magnitude and phase")
    _cluster_arguments(p)
    p.set_defaults(func=_frf)
    return p


def _frf(args) -> int:
    from cosim.analysis.frequency import stepped_sine
    from stewart_cosim.broadband import broadband

    runnable, start_values = _system(args)
    w = args.w or list(np.geomspace(args.w_min, args.w_max, args.points))
    if args.method == "stepped-sine":
        f = stepped_sine(runnable.path, args.input, args.output, w, source=args.source, amplitude=args.amplitude,
                         axis=args.axis, parameter_set=args.parameter_set or None, start_values=start_values,
                         scheme=args.scheme, cluster=_cluster(args), progress=sys.stderr.isatty())
    else:
        f = broadband(runnable.path, args.input, args.output, w_min=args.w_min, w_max=args.w_max, rms=args.amplitude,
                      source=args.source, axis=args.axis, parameter_set=args.parameter_set or None,
                      start_values=start_values, scheme=args.scheme)
    print(f"{'w [rad/s]':>12s} {'|H| [dB]':>10s} {'phase [deg]':>12s}" + ("  coherence" if f.coherence is not None else ""))
    step = max(1, len(f.w) // 40)
    for i in range(0, len(f.w), step):
        extra = f"  {f.coherence[i]:.4f}" if f.coherence is not None else ""
        print(f"{f.w[i]:12.4g} {f.mag_dB[i]:10.3f} {f.phase_deg[i]:12.2f}{extra}")
    unstable = [p.w for p in f.points if not p.stable]
    if unstable:
        print(f"UNSTABLE: the response grew without bound at {', '.join(f'{x:g}' for x in unstable)} rad/s",
              file=sys.stderr)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(f.to_dict(), indent=1), encoding="utf-8")
        print(f"wrote {args.json}")
    if args.csv:
        Path(args.csv).parent.mkdir(parents=True, exist_ok=True)
        with open(args.csv, "w", encoding="utf-8") as fh:
            fh.write("w_rad_s,mag_dB,phase_deg" + (",coherence" if f.coherence is not None else "") + "\n")
            for i in range(len(f.w)):
                extra = f",{f.coherence[i]!r}" if f.coherence is not None else ""
                fh.write(f"{f.w[i]!r},{f.mag_dB[i]!r},{f.phase_deg[i]!r}{extra}\n")
        print(f"wrote {args.csv}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
        ax[0].semilogx(f.w, f.mag_dB, "o-", ms=3)
        ax[1].semilogx(f.w, f.phase_deg, "o-", ms=3)
        ax[0].set_ylabel(f"|{args.output} / {args.input}| [dB]", fontsize=8)
        ax[1].set_ylabel("phase [deg]")
        ax[1].set_xlabel(r"$\omega$ [rad/s]")
        for a in ax:
            a.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")
    return 0 if not unstable else 1


# --------------------------------------------------------------------------- regress
def add_regress(sub) -> argparse.ArgumentParser:
    from stewart_cosim.cli import add_system_arguments
    from stewart_cosim.experiments.regress import REFERENCE_DIR, SCENARIOS

    p = sub.add_parser(
        "regress", help="run the standard scenarios and compare with stored references",
        description=("Does a system that follows fmus/INTERFACE.md (say, with a vendor's controller or plant swapped "
                     "into the SSP) still behave? Runs the standard scenarios (" + ", ".join(SCENARIOS) + "), "
                     "compares every signal with its stored reference within a band, prints a pass/fail table "
                     "with the worst deviation per signal, writes a JUnit XML report, and exits 1 on any failure. "
                     "A signal the system names otherwise (a vendor controller's u[i] in mN for leg.force[i]) is "
                     "compared through the connection that feeds the same input as in the default system; one "
                     "that cannot be found so is skipped, and the table says so. "
                     "--update regenerates the references and their README's provenance line."),
        epilog=("examples:\n  stewart-cosim regress\n  stewart-cosim regress my_system.ssp --rtol 0.02 --junit regress.xml\n"
                "  stewart-cosim regress --update"),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_system_arguments(p)
    p.add_argument("--reference", default=str(REFERENCE_DIR), metavar="DIR",
                   help="reference folder (default: the package's regression references)")
    p.add_argument("--scenario", action="append", choices=list(SCENARIOS), help="run only these (repeatable)")
    p.add_argument("--junit", metavar="FILE", help="write a JUnit XML report")
    p.add_argument("--update", action="store_true", help="regenerate the references instead of comparing")
    p.add_argument("--allow-uncommitted", action="store_true",
                   help="with --update in a clone: write references from a tree with uncommitted changes (their "
                        "README then names the commit '+changes', a tree nobody can check out)")
    p.add_argument("--rtol", type=float,
                   help="band, relative part: fraction of each reference signal's range (time series); each "
                        "scenario keeps its absolute floor (--atol), so signals that are rounding noise pass")
    p.add_argument("--atol", type=float,
                   help="band, absolute part (each scenario's floor: 1e-15 in the signal's unit for the time "
                        "series, 1e-3 dB and deg for the Fig. 6 scenario)")
    p.add_argument("--dx", type=int, help="band: time slack in samples (default 0)")
    _cluster_arguments(p)
    p.set_defaults(func=_regress)
    return p


def _regress(args) -> int:
    from stewart_cosim.tree import FROM_CLONE
    from stewart_cosim.experiments import regress
    from stewart_cosim.experiments.reproduce import _git_commit

    if args.update and not FROM_CLONE and Path(args.reference).resolve() == regress.REFERENCE_DIR.resolve():
        print(f"refusing --update into the installed package's references ({regress.REFERENCE_DIR}): give "
              "--reference DIR for a folder of your own, or regenerate them in a clone (`pip install -e .`)",
              file=sys.stderr)
        return 2
    commit = _git_commit() if args.update else None
    if args.update and commit and commit.endswith("+changes") and not args.allow_uncommitted:
        print(f"refusing --update: the clone has uncommitted changes ({commit}), so the references would come "
              "from a tree that no commit holds. Commit (or stash) first, then regenerate, then commit the "
              "references; --allow-uncommitted writes them anyway", file=sys.stderr)
        return 2
    runnable, start_values = _system(args)
    names = args.scenario or list(regress.SCENARIOS)
    cluster = _cluster(args)
    if args.update:
        if start_values or args.parameter_set:
            print("refusing --update with --set/--parameter-set: references describe the system as packaged",
                  file=sys.stderr)
            return 2
        paths = regress.update_references(runnable.path, args.reference, names, commit=commit, cluster=cluster)
        for p in paths:
            print(f"wrote {p}")
        print(f"wrote {Path(args.reference) / 'README.md'}")
        return 0
    results = regress.run_scenarios(runnable.path, args.reference, names, start_values, cluster=cluster,
                                    rtol=args.rtol, atol=args.atol, dx=args.dx)
    print(regress.table(results))
    if args.junit:
        Path(args.junit).parent.mkdir(parents=True, exist_ok=True)
        regress.write_junit(results, Path(args.junit))
        print(f"wrote {args.junit}")
    return 0 if all(r.passed for r in results) else 1


def add_parser(sub):
    """Register all three (for :data:`stewart_cosim.cli.COMMAND_MODULES`)."""
    add_reproduce(sub)
    add_frf(sub)
    return add_regress(sub)
