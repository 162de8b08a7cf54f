"""The compiled stepping kernel against the Python loop and ecospy, side by side in one run, on one CPU.

``python benchmarks/bench_kernel.py [--quick] [--steps 20000] [--repeat 5] [--reproduce]``

Two systems, every variant pinned to the same CPU (``os.sched_setaffinity``: our
master in this process, ecospy in a child process pinned before it starts a thread),
interleaved, ``--repeat`` runs each, the **median** counts:

- the default system (``StewartPlatform`` + ``LADRC`` + ``BaseExcitation``, the Python
  FMUs with the project's FMI binary) and
- the fully native system (``ssp/native.ssd``: ``StewartPlatformNative``,
  ``LADRCNative``, ``BaseExcitationNative``; C only, no Python in the loop),

each stepped by our master with the compiled kernel (``cosim/kernel``) and with its
Python loop (``Simulation(kernel=False)``), Gauss-Seidel and Jacobi, no recorder; and by
ecospy 0.7.2 (Jacobi, its only scheme; ``init(parameter_set="default")``). Per step:
wall time, process CPU time (all threads), the real-time factor (0.5 ms over the wall
time) and the ratio to ecospy.

The floor of the native system: the three FMUs' own ``fmi2DoStep`` and the
``fmi2SetReal``/``fmi2GetReal`` of the values the system connects, measured from C
(``tests/hosts/fmi2_host.c``, mode ``time``, empty environment; mean per call), added
up (doStep: the median over the calls; set/get: the mean): what one macro step costs with
no master at all.

Results are checked: payload x after the last step of every variant of ours equals the
Python loop's run of the same scheme bit for bit, and ecospy's agrees with our Jacobi
run to the drift of its summed clock (see ``benchmarks/README.md``).

``--reproduce`` also times ``stewart-cosim reproduce`` (the full default report) once with the kernel
and once with ``STEWART_COSIM_KERNEL=0`` (each in a fresh process and output folder).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
for _p in (str(ROOT), str(HERE)):
    if _p not in sys.path:  # run from a checkout without installing
        sys.path.insert(0, _p)

import bench_native as N  # noqa: E402
import external_tools as X  # noqa: E402

H = N.H
PAYLOAD_X = N.PAYLOAD_X


@dataclass
class Variant:
    name: str
    system: str  # "default" | "native"
    scheme: str
    kind: str  # "kernel" | "python" | "ecos"
    runs: List[N.Run] = field(default_factory=list)
    last_x: Optional[float] = None
    error: str = ""

    @property
    def wall(self) -> float:
        return N.median([r.wall for r in self.runs])

    @property
    def cpu(self) -> float:
        return N.median([r.cpu for r in self.runs])


def run_ours(ssp, ssd_name, steps: int, scheme: str, kernel: bool, pin: Optional[int]):
    from cosim import Simulation

    ctx = X.pinned(pin) if pin is not None else _Nothing()
    with ctx:
        sim = Simulation(ssp, ssd_name=ssd_name, step_size=H, scheme=scheme, record=False, kernel=kernel)
        try:
            sim.initialize()
            w0, c0 = time.perf_counter(), time.process_time()
            sim.advance(steps)
            w1, c1 = time.perf_counter(), time.process_time()
            assert sim.step_index == steps and (sim._plan is not None) == kernel
            x = float(sim.get_value(PAYLOAD_X))
        finally:
            sim.close()
    return N.Run((w1 - w0) / steps, (c1 - c0) / steps, steps), x


class _Nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def floor_from_c(built: N.Built, work: Path, calls: int) -> Dict[str, float]:
    """us per macro step of the native system's FMI calls from the C host: {component: us, "sum": us}."""
    from fmpy import read_model_description

    exe = N.compile_host(work)
    io = N.connected_io(built.native)
    idents = {"plant": "StewartPlatformNative", "controller": "LADRCNative", "excitation": "BaseExcitationNative"}
    out = {}
    for comp, ident in idents.items():
        fmu = built.native.path.parent / "fmus" / f"{ident}.fmu"
        folder = work / "floor" / ident
        import zipfile

        with zipfile.ZipFile(fmu) as z:
            z.extractall(folder)
        md = read_model_description(str(folder / "modelDescription.xml"), validate=False)
        case = N.Case(ident, fmu, ins=io[comp][0], outs=io[comp][1])
        if comp == "excitation":
            case.strings, case.reals = {"signal": "sine"}, {"amplitude": 1e-4, "frequency": 60.6}
        r = N.host_time(exe, case, folder, md, calls)
        # doStep: the median (the mean carries the C host's outliers: page faults, preemption); set/get: means
        out[comp] = sum(x for x in (r.get("us_median_doStep", 0.0), r.get("us_per_setReal", 0.0),
                                    r.get("us_per_getReal", 0.0)) if x == x)
    out["sum"] = sum(out.values())
    return out


def time_reproduce(kernel: bool) -> float:
    env = dict(os.environ)
    env["STEWART_COSIM_KERNEL"] = "1" if kernel else "0"
    with tempfile.TemporaryDirectory(prefix="bench-reproduce-") as out:
        w0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "stewart_cosim.cli", "reproduce", "--out", out],
                              env=env, capture_output=True, text=True, cwd=str(ROOT))
        if proc.returncode != 0:
            raise RuntimeError(f"reproduce exited {proc.returncode}: {proc.stderr[-500:]}")
        return time.perf_counter() - w0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--calls", type=int, default=20000, help="calls per FMU for the C floor")
    ap.add_argument("--quick", action="store_true", help="4000 steps, 3 repetitions")
    ap.add_argument("--reproduce", action="store_true", help="also time `stewart-cosim reproduce` with and without")
    a = ap.parse_args(argv)
    if a.quick:
        a.steps, a.repeat, a.calls = 4000, 3, 4000
    pin = X.pin_cpu()
    print(N.machine_line())
    print(f"pinned to CPU {pin}" if pin is not None else "one CPU only: nothing to pin")
    with tempfile.TemporaryDirectory(prefix="bench-kernel-") as tmp:
        work = Path(tmp)
        built = N.build_everything(work)
        default_folder = N.extract(built.default, work / "ssp_default_other")
        systems = {"default": (built.default, None, default_folder),
                   "native": (built.native.path, built.native.ssd_name, built.native_other)}
        variants: List[Variant] = []
        for system in systems:
            for scheme in ("gauss-seidel", "jacobi"):
                for kind in ("kernel", "python"):
                    label = "ours, compiled kernel" if kind == "kernel" else "ours, Python loop"
                    variants.append(Variant(label, system, scheme, kind))
            v = Variant("ecospy 0.7.2", system, "jacobi", "ecos")
            v.error = X.availability("ecos") or ""
            variants.append(v)
        floors: List[Dict[str, float]] = []
        spent0 = N.cpu_sample()
        for r in range(a.repeat):
            for v in variants:
                if v.error:
                    continue
                ssp, ssd_name, other = systems[v.system]
                try:
                    if v.kind == "ecos":
                        v.runs.append(N.run_external("ecos", other, a.steps, pin))
                    else:
                        run, x = run_ours(ssp, ssd_name, a.steps, v.scheme, v.kind == "kernel", pin)
                        v.runs.append(run)
                        v.last_x = x
                except Exception as e:  # a tool failing must not stop the benchmark
                    v.error = f"{type(e).__name__}: {e}"
            try:
                floors.append(floor_from_c(built, work, a.calls))
            except Exception as e:
                print(f"  the C floor failed: {type(e).__name__}: {e}")
            print(f"  repetition {r + 1}/{a.repeat} done", flush=True)
        spent1 = N.cpu_sample()
        for v in variants:
            if v.kind == "ecos" and not v.error:
                try:
                    v.last_x = N.run_child("ecos", systems[v.system][2], a.steps, "trace", None)["x"][-1]
                except Exception as e:
                    v.error = f"trace: {e}"
        report(variants, floors, a)
        print(N.load_note(spent0, spent1))
    if a.reproduce:
        print("\nstewart-cosim reproduce (one run each, fresh process):")
        for kernel in (True, False):
            try:
                print(f"  {'with the kernel' if kernel else 'STEWART_COSIM_KERNEL=0'}: {time_reproduce(kernel):.1f} s")
            except Exception as e:
                print(f"  {'kernel' if kernel else 'python'}: failed: {e}")
    return 0


def report(variants: List[Variant], floors: List[Dict[str, float]], a) -> None:
    floor = {k: N.median([f[k] for f in floors]) for k in (floors[0] if floors else {})}
    print()
    print(f"{a.steps} steps of {H * 1e3:g} ms, no recorder, all on one CPU, median of {a.repeat} runs, interleaved. "
          "x ecospy: over ecospy on the same system (wall); CPU/wall: process CPU time over wall time.")
    w = max(len(v.name) for v in variants) + 1
    print(f"{'system':8s} {'variant':{w}s} {'scheme':13s} {'us/step':>8s} {'CPU us':>7s} {'CPU/wall':>8s} "
          f"{'RTF':>6s} {'x ecospy':>8s} {'x floor':>7s}  payload x at the end")
    for system in ("default", "native"):
        ecos = next(v for v in variants if v.system == system and v.kind == "ecos")
        for v in (v for v in variants if v.system == system):
            if not v.runs:
                print(f"{system:8s} {v.name:{w}s} {v.scheme:13s} not run: {v.error}")
                continue
            x_ecos = v.wall / ecos.wall if ecos.runs else float("nan")
            x_floor = v.wall * 1e6 / floor["sum"] if system == "native" and floor else float("nan")
            ref = next((u for u in variants if u.system == system and u.scheme == v.scheme and u.kind == "python"),
                       None)
            if v.kind == "python":
                agree = "reference"
            elif ref is None or ref.last_x is None or v.last_x is None:
                agree = "-"
            elif v.kind == "kernel":
                agree = "identical" if v.last_x == ref.last_x else f"DIFFERS: {v.last_x!r} vs {ref.last_x!r}"
            else:
                d = abs(v.last_x - ref.last_x) / max(abs(ref.last_x), 1e-300)
                agree = f"{d:.1e} relative"
            print(f"{system:8s} {v.name:{w}s} {v.scheme:13s} {N.fmt(v.wall * 1e6, 1):>8s} {N.fmt(v.cpu * 1e6, 1):>7s} "
                  f"{N.fmt(v.cpu / v.wall):>8s} {N.fmt(H / v.wall, 1):>6s} {N.fmt(x_ecos):>8s} {N.fmt(x_floor):>7s}  "
                  f"{agree}" + (f" [{v.error}]" if v.error else ""))
    if floor:
        parts = ", ".join(f"{k} {N.fmt(floor[k])} us" for k in ("plant", "controller", "excitation"))
        print(f"floor (native, from C, doStep + setReal + getReal per step): {N.fmt(floor['sum'])} us ({parts})")


if __name__ == "__main__":
    sys.exit(main())
