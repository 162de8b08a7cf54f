"""Where a step of our master goes: a sampling profile of the stepping loop, split by FMI call.

Runs our master on the default system (or the trivial one of ``bench_master.py``)
in a child process under py-spy (``--native``, so time in ctypes, the pythonfmu
wrapper and numpy is seen) and attributes every sample taken inside the stepping
loop to the loop line it was taken under (``fmi2SetReal``, ``fmi2DoStep``,
``fmi2GetReal``, the input gather, the observers, the loop's own bytecode), split
into the FMUs' Python code and native code. Without py-spy it falls back to
``cProfile`` (which inflates every Python call; read it for the ranking only).

    python benchmarks/profile_master.py [--steps 30000] [--system default|trivial] [--scheme jacobi]
                                        [--record] [--csv]
"""
from __future__ import annotations

import argparse
import collections
import inspect
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
for p in (str(ROOT), str(HERE)):
    if p not in sys.path:
        sys.path.insert(0, p)

TARGET = '''
import sys
sys.path[:0] = {paths!r}
from cosim import Simulation, CSVRecorder
recs = [CSVRecorder({csv!r})] if {csv!r} else []
s = Simulation({ssp!r}, scheme={scheme!r}, record={record!r}, recorders=recs)
s.initialize()
{pre}
s.advance({steps})
{post}
s.close()
'''

CALLS = [  # (label, pattern of the loop line)
    ("gather inputs (ndarray.take)", r"take\(src"),
    ("fmi2SetReal", r"set_real\(\*set_args\)"),
    ("fmi2DoStep", r"do_step\(comp, t, h, 1\)"),
    ("fmi2GetReal", r"get_real\(\*get_args\)"),
    ("observers (recorders)", r"hook\(k1_"),
]


def loop_lines(scheme: str):
    from cosim import master

    fn = master.Simulation._loop_gauss_seidel if scheme == "gauss-seidel" else master.Simulation._loop_jacobi
    src, first = inspect.getsourcelines(fn)
    labels = {}
    for i, line in enumerate(src):
        for label, pat in CALLS:
            if re.search(pat, line):
                labels[first + i] = label
    return fn.__name__, labels


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30000)
    ap.add_argument("--system", choices=("default", "trivial"), default="default")
    ap.add_argument("--scheme", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    ap.add_argument("--record", action="store_true", help="with the in-memory recorder")
    ap.add_argument("--csv", action="store_true", help="with a CSV recorder (all outputs)")
    ap.add_argument("--rate", type=int, default=500, help="py-spy samples per second")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="profile_master_") as tmp:
        work = Path(tmp)
        if args.system == "default":
            from stewart_cosim.system import default_ssp

            ssp = default_ssp(work / "build")
        else:
            import bench_master

            (work / "t").mkdir()
            ssp = bench_master.make_ssp(work / "t", bench_master.build(work / "t"))
        pyspy = shutil.which("py-spy")
        csv = str(work / "out.csv") if args.csv else ""
        loop_name, labels = loop_lines(args.scheme)
        print(f"profile of our master ({args.scheme}, {'in-memory recorder' if args.record else 'no recorder'}"
              f"{', CSV recorder' if csv else ''}) on the {args.system} system, {args.steps} steps")
        if pyspy:
            script = TARGET.format(paths=[str(ROOT)], ssp=str(ssp), scheme=args.scheme, record=args.record,
                                   csv=csv, steps=args.steps, pre="", post="")
            (work / "target.py").write_text(script)
            raw = work / "profile.txt"
            proc = subprocess.run([pyspy, "record", "--native", "-r", str(args.rate), "-f", "raw", "-o", str(raw),
                                   "--", sys.executable, str(work / "target.py")], capture_output=True, text=True)
            if proc.returncode != 0 or not raw.exists():
                print("py-spy failed:", (proc.stderr.strip().splitlines() or ["?"])[-1])
                return
            total = inloop = 0
            split = collections.Counter()
            for line in raw.read_text().splitlines():
                stack, n = line.rsplit(" ", 1)
                n = int(n)
                total += n
                frames = stack.split(";")
                idx = [j for j, f in enumerate(frames) if f"{loop_name} (" in f]
                if not idx:
                    continue
                inloop += n
                i = idx[-1]
                m = re.search(r":(\d+)\)", frames[i])
                label = labels.get(int(m.group(1)), "the loop's own bytecode") if m else "?"
                below = frames[i + 1:]
                if not below:
                    kind = "master (Python)"
                elif any(re.search(r"\.py:\d+\)", f) for f in below):
                    kind = "FMU Python code"
                else:
                    kind = "native: ctypes, pythonfmu wrapper, numpy"
                if label == "observers (recorders)" and kind == "FMU Python code":
                    kind = "recorder Python code"
                split[(label, kind)] += n
            print(f"py-spy: {total} samples, {inloop} inside {loop_name} ({100 * inloop / max(total, 1):.0f}%; "
                  "the rest is start-up: imports, extraction, instantiation)")
            per_label = collections.Counter()
            for (label, _), n in split.items():
                per_label[label] += n
            print(f"{'share of the stepping loop':28s} {'%':>6s}   of which")
            for label, n in per_label.most_common():
                parts = ", ".join(f"{kind} {100 * m / inloop:.1f}%" for (l2, kind), m in split.most_common()
                                  if l2 == label)
                print(f"{label:28s} {100 * n / inloop:6.1f}   {parts}")
        else:
            import cProfile
            import pstats

            from cosim import CSVRecorder, Simulation

            print("py-spy not found (pip install py-spy): cProfile, which inflates every Python call")
            s = Simulation(ssp, scheme=args.scheme, record=args.record,
                           recorders=[CSVRecorder(csv)] if csv else [])
            s.initialize()
            pr = cProfile.Profile()
            pr.enable()
            s.advance(args.steps)
            pr.disable()
            s.close()
            pstats.Stats(pr).sort_stats("tottime").print_stats(20)


if __name__ == "__main__":
    main()
