"""Native (C) FMUs against the Python ones, side by side in one run: one doStep, and the whole system.

``python benchmarks/bench_native.py [--quick] [--steps 20000] [--calls 20000] [--repeat 5] [--no-c-host]``

1. **doStep table**: one ``fmi2DoStep`` (and one ``fmi2SetReal``/``fmi2GetReal`` of the
   variables the system connects) of
   - the Python plant (``StewartPlatform``) in linear mode; in nonlinear mode *before*
     (numpy: a copy of the built FMU without ``resources/stewart_plant_core.so``, so the
     slave falls back to numpy) and *after* (the compiled core generated from the numpy
     model); the native plant ``StewartPlatformNative`` (nonlinear, 1 RK4 substep);
   - the Python controller ``LADRC`` and the native ``LADRCNative``; the Python
     excitation ``BaseExcitation`` (sine), which stays Python in the native system;
   - the floor: ``benchmarks/empty_fmu.c``, an FMI 2.0 FMU in C whose doStep does
     nothing (one Real input, one Real output), packed here with a hand-written
     model description.

   Measured from Python through fmpy's raw ctypes functions (``FMU2Slave._functions``,
   as ``bench_fmus.py`` and our master call them), and from the C host
   ``tests/hosts/fmi2_host.c`` (mode ``time``, run with an empty environment; it times
   every call with ``clock_gettime``, which adds about 0.02 us to each).
2. **System table**: the default system (plant + LADRC + excitation, 42 connections),
   our master (``cosim.Simulation``, no recorder), Gauss-Seidel: Python FMUs with the
   plant linear, nonlinear (compiled core) and nonlinear in numpy (before; fewer steps);
   the native plant + native controller (``ssp/native.ssd``; the excitation stays
   Python), Gauss-Seidel and Jacobi (also pinned to 1 CPU); the same native system in
   ecospy and libcosimpy (Jacobi, no observer; each in a child process, pinned to one
   CPU and not). Per-step wall and CPU time and the real-time factor (0.5 ms over the
   wall time per step). Results: payload x (``plant.payload.pose[1]``) after every
   step of an untimed run of each tool, against our Jacobi run (Jacobi tools) or the
   matching Gauss-Seidel run; the largest difference over the largest |x| of the
   reference is printed.
3. Ratios of numbers measured in this run, and where a step of our master goes on
   the native system (each FMI call timed alone through the master's own ctypes
   arguments).

Every variant is repeated ``--repeat`` times, the variants interleaved so that load
hits all alike; the tables show the **median** of the repetitions. Only stepping is
timed. libcosimpy and ecospy are skipped with a note when not installed
(``pip install -r benchmarks/requirements.txt``). Nothing here is a test.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from ctypes import byref, c_double, c_uint, c_void_p
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
for _p in (str(ROOT), str(HERE)):
    if _p not in sys.path:  # run from a checkout without installing
        sys.path.insert(0, _p)

import external_tools as X  # noqa: E402

H = 5e-4
PAYLOAD_X = "plant.payload.pose[1]"
MARK = "@@NATIVE "
EMPTY_SOURCE = HERE / "empty_fmu.c"
HOST_SOURCE = ROOT / "tests" / "hosts" / "fmi2_host.c"
NUMPY_SLOWDOWN = 50  # the numpy nonlinear plant takes this many times fewer doStep calls
NUMPY_SYSTEM_SLOWDOWN = 20  # and this many times fewer system steps

EMPTY_MD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="BenchEmptyC" guid="{guid}"
    description="benchmarks/empty_fmu.c: FMI 2.0 co-simulation in C, a doStep that does nothing (the floor)"
    generationTool="benchmarks/bench_native.py" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="BenchEmptyC" canHandleVariableCommunicationStepSize="true"
      canNotUseMemoryManagementFunctions="true"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous"
        description="input, ignored"><Real start="0.0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous" initial="exact"
        description="output, always 0"><Real start="0.0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2" dependencies=""/></Outputs>
  </ModelStructure>
</fmiModelDescription>
"""


def median(xs: Sequence[float]) -> float:
    xs = [x for x in xs if x == x]
    return statistics.median(xs) if xs else float("nan")


def fmt(x: float, digits: int = 2) -> str:
    if x != x:
        return "-"
    if abs(x) >= 100:
        return f"{x:.0f}"
    if abs(x) >= 10:
        return f"{x:.1f}"
    if abs(x) < 0.1:
        return f"{x:.3f}"
    return f"{x:.{digits}f}"


# --------------------------------------------------------------------------- building
def build_empty_fmu(work: Path) -> Path:
    """``benchmarks/empty_fmu.c`` compiled and packed with its model description into ``work/BenchEmptyC.fmu``."""
    from stewart_cosim.build import _platform_dir
    from cosim.fmi.compile import compile_shared, fmi_headers

    guid = re.search(r'#define EMPTY_GUID "([^"]+)"', EMPTY_SOURCE.read_text()).group(1)
    lib = compile_shared([EMPTY_SOURCE], work / "lib", "BenchEmptyC", include_dirs=[fmi_headers("2")])
    fmu = work / "BenchEmptyC.fmu"
    ext = ".dylib" if sys.platform == "darwin" else ".so"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", EMPTY_MD.format(guid=guid))
        z.write(lib, f"binaries/{_platform_dir()}/BenchEmptyC{ext}")
        z.write(EMPTY_SOURCE, "sources/empty_fmu.c")
    return fmu


def without_plant_core(fmu: Path, out: Path) -> Path:
    """A copy of the plant FMU without its compiled core: its nonlinear mode runs in numpy (the 'before')."""
    out.parent.mkdir(parents=True, exist_ok=True)
    dropped = []
    with zipfile.ZipFile(fmu) as zi, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zo:
        for info in zi.infolist():
            if Path(info.filename).name.startswith("stewart_plant_core"):
                dropped.append(info.filename)
                continue
            zo.writestr(info, zi.read(info))
    if not dropped:
        print(f"note: {fmu.name} carries no compiled plant core: its nonlinear mode is numpy in both rows")
    return out


def extract(ssp: Path, folder: Path) -> Path:
    if folder.exists():
        shutil.rmtree(folder)
    with zipfile.ZipFile(ssp) as z:
        z.extractall(folder)
    return folder


def numpy_system(default_ssp: Path, numpy_plant: Path, folder: Path) -> Path:
    """The default system as a folder whose plant FMU is the copy without the compiled core."""
    extract(default_ssp, folder)
    shutil.copy(numpy_plant, folder / "resources" / "StewartPlatform.fmu")
    return folder


def native_package_for_other_tools(native, folder: Path) -> Path:
    """A folder whose ``SystemStructure.ssd`` IS the native variant (libcosim and ecos read only that name).

    ``native``: the :class:`stewart_cosim.system.RunnableSSP` of ``ssp/native.ssd``. The folder holds
    the variant as ``SystemStructure.ssd``, the ``.ssv`` files and the FMUs it names, under
    ``resources/`` as in the package.
    """
    extract(native.path, folder)
    if native.ssd_name is not None:  # a package that carries the variant beside its own SystemStructure.ssd
        (folder / native.ssd_name).replace(folder / "SystemStructure.ssd")
    from cosim.ssp import read_ssd

    used = {c.source for c in read_ssd(folder).system.components}
    for f in (folder / "resources").glob("*.fmu"):
        if f"resources/{f.name}" not in used:
            f.unlink()
    return folder


@dataclass
class Built:
    fmus: Dict[str, Path]
    default: Path  # the default system, packed
    native: object  # RunnableSSP of ssp/native.ssd
    numpy_folder: Path  # the default system with the numpy-only plant
    native_other: Path  # the native variant as SystemStructure.ssd, for libcosim/ecos
    empty: Path


def build_everything(work: Path) -> Built:
    from stewart_cosim.system import runnable_ssp

    build_dir = work / "build"
    default = runnable_ssp(None, build_dir=build_dir)
    native = runnable_ssp(ROOT / "ssp" / "native.ssd", build_dir=build_dir)
    fdir = build_dir / "fmus"
    fmus = {n: fdir / f"{n}.fmu" for n in ("StewartPlatform", "LADRC", "BaseExcitation", "StewartPlatformNative",
                                           "LADRCNative")}
    numpy_plant = without_plant_core(fmus["StewartPlatform"], work / "numpy" / "StewartPlatform.fmu")
    fmus["StewartPlatform (numpy)"] = numpy_plant
    return Built(fmus, default.path, native, numpy_system(default.path, numpy_plant, work / "ssp_numpy"),
                 native_package_for_other_tools(native, work / "ssp_native_other"), build_empty_fmu(work / "empty"))


# --------------------------------------------------------------------------- 1. doStep
@dataclass
class Case:
    """One FMU configuration of the doStep table."""

    label: str
    fmu: Path
    strings: Dict[str, str] = field(default_factory=dict)
    reals: Dict[str, float] = field(default_factory=dict)
    ins: List[str] = field(default_factory=list)  # Real inputs set by one setReal (the system's connections)
    outs: List[str] = field(default_factory=list)  # Real outputs read by one getReal
    expect_log: str = ""  # a log line that must appear at initialization (which nonlinear path)
    slow: int = 1  # calls divided by this
    fmpy: Dict[str, List[float]] = field(default_factory=dict)
    host: Dict[str, List[float]] = field(default_factory=dict)
    note: str = ""


def connected_io(native: object) -> Dict[str, tuple]:
    """``{component: (input names set, output names read)}`` per step by our master on the native system."""
    from cosim import Simulation

    sim = Simulation(native.path, ssd_name=native.ssd_name, step_size=H, record=False)
    try:
        sim.initialize()
        out = {}
        for p in sim._step_ports:
            md = sim.model_descriptions[p.instance.name]
            by_vr = {v.valueReference: v.name for v in md.modelVariables if v.type == "Real"}
            ins = [by_vr[v] for v in p.real_in_vr] if p.real_in_vr is not None else []
            outs = [by_vr[v] for v in p.real_out_vr] if p.real_out_vr is not None else []
            out[p.instance.name] = (ins, outs)
    finally:
        sim.close()
    return out


class FmpySlave:
    """One FMU instance under fmpy, its log captured; timed through the raw ctypes functions."""

    def __init__(self, case: Case, folder: Path, name: str = "bench"):
        from fmpy import extract as fmpy_extract
        from fmpy import read_model_description
        from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)

        self.log: List[str] = []
        md = read_model_description(str(case.fmu), validate=False)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.folder = fmpy_extract(str(case.fmu), unzipdir=str(folder))
        self.f = FMU2Slave(guid=md.guid, unzipDirectory=self.folder, modelIdentifier=md.coSimulation.modelIdentifier,
                           instanceName=name)
        cb = fmi2CallbackFunctions()

        def logger(env, inst, status, cat, msg):
            self.log.append((msg or b"").decode("utf-8", "replace"))

        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(byref(cb))
        except Exception:
            pass
        self._cb = cb  # keep alive
        self.f.instantiate(callbacks=cb, loggingOn=True)
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()
        for k, v in case.strings.items():
            self.f.setString([self.vr[k]], [v])
        for k, v in case.reals.items():
            self.f.setReal([self.vr[k]], [v])
        self.f.exitInitializationMode()
        if case.expect_log and not any(case.expect_log in line for line in self.log):
            raise RuntimeError(f"{case.label}: expected a log line with {case.expect_log!r}, got {self.log}")
        # the component as a c_void_p object, as our master passes it (no per-call conversion of an int)
        self.fn, self.c = self.f._functions, c_void_p(self.f.component)
        self.t = 0.0
        self.ins = self._arrays(case.ins)
        self.outs = self._arrays(case.outs)

    def _arrays(self, names: Sequence[str]) -> tuple:
        """(value references, values, count) as ctypes arrays, as the master passes them."""
        return (c_uint * len(names))(*[self.vr[n] for n in names]), (c_double * len(names))(), len(names)

    def time_do_step(self, n: int) -> tuple:
        """(wall, CPU time of this thread) per call [s]."""
        do_step, c, t0 = self.fn["fmi2DoStep"], self.c, self.t
        w0, c0 = time.perf_counter(), time.thread_time()
        for k in range(n):
            do_step(c, t0 + k * H, H, 1)
        w1, c1 = time.perf_counter(), time.thread_time()
        self.t = t0 + n * H
        return (w1 - w0) / n, (c1 - c0) / n

    def time_set(self, n: int) -> float:
        vrs, vals, m = self.ins
        if not m:
            return float("nan")
        set_real, c = self.fn["fmi2SetReal"], self.c
        w0 = time.perf_counter()
        for _ in range(n):
            set_real(c, vrs, m, vals)
        return (time.perf_counter() - w0) / n

    def time_get(self, n: int) -> float:
        vrs, vals, m = self.outs
        if not m:
            return float("nan")
        get_real, c = self.fn["fmi2GetReal"], self.c
        w0 = time.perf_counter()
        for _ in range(n):
            get_real(c, vrs, m, vals)
        return (time.perf_counter() - w0) / n

    def close(self):
        self.f.terminate()
        self.f.freeInstance()


def compile_host(work: Path) -> Path:
    from cosim.fmi.compile import find_compiler, fmi_headers

    exe = work / "fmi2_host"
    cc = find_compiler()
    cmd = [*cc.command, "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{fmi_headers('2')}", str(HOST_SOURCE),
           "-o", str(exe), "-ldl", "-lm"]  # as tests/anyhost/conftest.py compiles it
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


def host_time(exe: Path, case: Case, folder: Path, md, calls: int) -> Dict[str, float]:
    """One run of the C host's ``time`` mode on an extracted FMU, with an empty environment."""
    vr = {v.name: v.valueReference for v in md.modelVariables}
    args = [str(exe), "time", "--no-logging", "--warmup", str(max(20, 200 // case.slow))]
    for k, v in case.strings.items():
        args += ["--set-string", f"{vr[k]}={v}"]
    for k, v in case.reals.items():
        args += ["--set", f"{vr[k]}={v!r}"]
    if case.ins:
        args += ["--in", ",".join(str(vr[n]) for n in case.ins)]
    if case.outs:
        args += ["--out", ",".join(str(vr[n]) for n in case.outs)]
    args += [str(folder), md.coSimulation.modelIdentifier, md.guid, repr(H), str(calls)]
    done = subprocess.run(args, env={}, capture_output=True, text=True, timeout=900)
    if done.returncode != 0:
        raise RuntimeError(f"C host exit {done.returncode}: {done.stderr.strip()[-300:]}")
    return {k: float(v) for k, v in (line.split("=", 1) for line in done.stdout.split() if "=" in line)
            if k.startswith("us_")}


def bench_dostep(built: Built, work: Path, calls: int, repeat: int, c_host: bool) -> Dict[str, Case]:
    io = connected_io(built.native)
    plant_io, ctrl_io, exc_io = io["plant"], io["controller"], io["excitation"]
    F = built.fmus
    nl = {"solver.mode": "nonlinear"}
    cases = [
        Case("floor: empty C FMU (benchmarks/empty_fmu.c)", built.empty, ins=["u"], outs=["y"]),
        Case("StewartPlatform (Python), linear", F["StewartPlatform"], ins=plant_io[0], outs=plant_io[1]),
        Case("StewartPlatform (Python), nonlinear, before: numpy", F["StewartPlatform (numpy)"], strings=nl,
             ins=plant_io[0], outs=plant_io[1], expect_log="nonlinear mode in numpy", slow=NUMPY_SLOWDOWN),
        Case("StewartPlatform (Python), nonlinear, after: compiled core", F["StewartPlatform"], strings=nl,
             ins=plant_io[0], outs=plant_io[1], expect_log="nonlinear mode in compiled C"),
        Case("StewartPlatformNative (C), nonlinear, 1 substep", F["StewartPlatformNative"], ins=plant_io[0],
             outs=plant_io[1]),
        Case("LADRC (Python)", F["LADRC"], ins=ctrl_io[0], outs=ctrl_io[1]),
        Case("LADRCNative (C)", F["LADRCNative"], ins=ctrl_io[0], outs=ctrl_io[1]),
        Case("BaseExcitation (Python), sine", F["BaseExcitation"], strings={"signal": "sine"},
             reals={"amplitude": 1e-4, "frequency": 60.6}, ins=exc_io[0], outs=exc_io[1]),
    ]
    exe, folders = None, {}
    if c_host:
        try:
            exe = compile_host(work)
        except Exception as e:
            print(f"C host not run: compiling {HOST_SOURCE.name} failed: {e}")
    if exe is not None:
        from fmpy import read_model_description

        for c in cases:
            folder = work / "host" / re.sub(r"[^A-Za-z0-9]+", "_", c.label)
            with zipfile.ZipFile(c.fmu) as z:
                z.extractall(folder)
            folders[c.label] = (folder, read_model_description(str(folder / "modelDescription.xml"), validate=False))
    print(f"doStep: {len(cases)} FMUs x {repeat} repetitions of {calls} calls (numpy plant: {calls // NUMPY_SLOWDOWN})"
          " through fmpy ctypes" + (" and in the C host (each repetition: all FMUs in fmpy, then all in the C host)"
                                    if exe is not None else ""), flush=True)
    slaves = {c.label: FmpySlave(c, work / "fmpy" / re.sub(r"[^A-Za-z0-9]+", "_", c.label)) for c in cases}
    try:
        for r in range(repeat):
            for c in cases:
                s, n = slaves[c.label], max(1, calls // c.slow)
                wall, cpu = s.time_do_step(n)
                c.fmpy.setdefault("doStep", []).append(wall * 1e6)
                c.fmpy.setdefault("doStep_cpu", []).append(cpu * 1e6)
                c.fmpy.setdefault("setReal", []).append(s.time_set(n) * 1e6)
                c.fmpy.setdefault("getReal", []).append(s.time_get(n) * 1e6)
            for c in cases if exe is not None else ():
                if c.note:
                    continue
                try:
                    res = host_time(exe, c, *folders[c.label], max(1, calls // c.slow))
                except Exception as e:
                    c.note = str(e)
                    continue
                for key, out in (("doStep", "us_per_doStep"), ("doStep_median", "us_median_doStep"),
                                 ("setReal", "us_per_setReal"), ("getReal", "us_per_getReal")):
                    c.host.setdefault(key, []).append(res.get(out, float("nan")))
    finally:
        for s in slaves.values():
            s.close()
    return {c.label: c for c in cases}


def dostep_numbers(c: Case) -> Dict[str, float]:
    """Medians over the repetitions of each measured quantity of one case (us)."""
    out = {f"fmpy_{k}": median(v) for k, v in c.fmpy.items()}
    out.update({f"c_{k}": median(v) for k, v in c.host.items()})
    return out


def print_dostep(cases: Dict[str, Case], calls: int, repeat: int) -> None:
    nums = {k: dostep_numbers(c) for k, c in cases.items()}
    floor = nums[next(iter(cases))]
    print()
    print(f"DOSTEP: one call [us], median of {repeat} repetitions of {calls} calls each (the numpy plant: "
          f"{calls // NUMPY_SLOWDOWN}).\n"
          "fmpy: raw ctypes calls from Python; wall = wall time per call, CPU = this thread's CPU time per call "
          "(not counting time the OS gave to other processes), 'x floor' = CPU over the empty C FMU's CPU.\n"
          "C host: tests/hosts/fmi2_host.c 'time', empty environment, each call timed with clock_gettime: mean and "
          "median per call, 'x floor' = medians.\n"
          "setReal/getReal: one call with the Real variables the system connects (n in/out), us per call "
          "(fmpy: wall; C host: mean).")
    w = max(len(k) for k in cases) + 1
    print(f"{'FMU':{w}s} {'n in/out':>8s} | {'fmpy wall':>9s} {'CPU':>7s} {'x floor':>7s} {'setReal':>7s} "
          f"{'getReal':>7s} | {'C mean':>7s} {'median':>7s} {'x floor':>7s} {'setReal':>7s} {'getReal':>7s}")
    c_floor = floor.get("c_doStep_median", float("nan"))
    for k, c in cases.items():
        n = nums[k]
        g = lambda key: n.get(key, float("nan"))  # noqa: E731
        print(f"{k:{w}s} {f'{len(c.ins)}/{len(c.outs)}':>8s} | {fmt(g('fmpy_doStep')):>9s} "
              f"{fmt(g('fmpy_doStep_cpu')):>7s} {fmt(g('fmpy_doStep_cpu') / floor['fmpy_doStep_cpu']):>7s} "
              f"{fmt(g('fmpy_setReal')):>7s} {fmt(g('fmpy_getReal')):>7s} | {fmt(g('c_doStep')):>7s} "
              f"{fmt(g('c_doStep_median')):>7s} {fmt(g('c_doStep_median') / c_floor):>7s} "
              f"{fmt(g('c_setReal')):>7s} {fmt(g('c_getReal')):>7s}" + (f"  ({c.note})" if c.note else ""))


# --------------------------------------------------------------------------- 2. the system
@dataclass
class Run:
    wall: float  # s per step
    cpu: float  # s per step, all threads
    steps: int


@dataclass
class Variant:
    name: str
    fn: Callable[[], Run]
    scheme: str
    trace: Optional[Callable[[], List[float]]] = None  # payload x after every step (untimed run)
    ref: Optional["Variant"] = None  # the variant whose trace this one must match
    twin: Optional["Variant"] = None  # the variant whose trace stands for this one (same tool, not pinned)
    ours: Optional["Variant"] = None  # our master's run this one's time is compared with
    cpus: str = "all"
    runs: List[Run] = field(default_factory=list)
    error: str = ""
    x: Optional[List[float]] = None

    @property
    def wall(self) -> float:
        return median([r.wall for r in self.runs])

    @property
    def cpu(self) -> float:
        return median([r.cpu for r in self.runs])

    @property
    def trace_x(self) -> Optional[List[float]]:
        return self.x if self.x is not None else (self.twin.x if self.twin is not None else None)


def run_cosim(ssp, steps: int, scheme: str, ssd_name=None, start_values=None, expect: str = "",
              pin: Optional[int] = None) -> Run:
    if pin is not None:
        with X.pinned(pin):
            return run_cosim(ssp, steps, scheme, ssd_name, start_values, expect)
    from cosim import Simulation

    sim = Simulation(ssp, ssd_name=ssd_name, step_size=H, scheme=scheme, record=False, start_values=start_values)
    try:
        sim.initialize()
        if expect:
            check_plant_path(sim, expect)
        w0, c0 = time.perf_counter(), time.process_time()
        sim.advance(steps)
        w1, c1 = time.perf_counter(), time.process_time()
        assert sim.step_index == steps
    finally:
        sim.close()
    return Run((w1 - w0) / steps, (c1 - c0) / steps, steps)


def run_raw(ssp, steps: int, ssd_name=None) -> Run:
    """The FMI calls of our Gauss-Seidel loop on the master's own ctypes arguments, with no master logic
    (as ``bench_master.run_raw_floor``): what the FMUs and the ctypes crossings cost per step."""
    from cosim import Simulation

    sim = Simulation(ssp, ssd_name=ssd_name, step_size=H, record=False)
    try:
        sim.initialize()
        if any(p.transform is not None or p.disc_in or p.disc_out for p in sim._step_ports):
            raise RuntimeError("the raw loop handles Real connections without linear transformations only")
        calls = [(p.real_in_src, p.real_in_buf, p.instance.functions["fmi2SetReal"], p.set_args,
                  p.instance.functions["fmi2DoStep"], p.comp, p.instance.functions["fmi2GetReal"], p.get_args)
                 for p in sim._step_ports]
        take = sim._bus.take
        w0, c0 = time.perf_counter(), time.process_time()
        for k in range(steps):
            t = k * H
            for src, buf, set_real, set_args, do_step, comp, get_real, get_args in calls:
                if set_args is not None:
                    if src is not None:
                        take(src, out=buf, mode="clip")
                    set_real(*set_args)
                do_step(comp, t, H, 1)
                if get_args is not None:
                    get_real(*get_args)
        w1, c1 = time.perf_counter(), time.process_time()
    finally:
        sim.close()
    return Run((w1 - w0) / steps, (c1 - c0) / steps, steps)


def check_plant_path(sim, expect: str) -> None:
    lines = next(i for i in sim._instances if i.name == "plant").log_lines()
    if not any(expect in line for line in lines):
        raise RuntimeError(f"the plant does not log {expect!r}: {lines[-3:]}")


def trace_cosim(ssp, steps: int, scheme: str, ssd_name=None, start_values=None) -> List[float]:
    from cosim import Simulation

    sim = Simulation(ssp, ssd_name=ssd_name, step_size=H, scheme=scheme, record=True, output=[PAYLOAD_X],
                     start_values=start_values)
    try:
        sim.advance(steps)
        res = sim.result
    finally:
        sim.close()
    return [float(v) for v in res[PAYLOAD_X][1:]]


def run_child(tool: str, ssp: Path, steps: int, mode: str, pin: Optional[int]) -> dict:
    spec = {"tool": tool, "ssp": str(ssp), "steps": int(steps), "h": H, "mode": mode, "pin": pin}
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", json.dumps(spec)],
                          env=X.child_env(tool), capture_output=True, text=True, timeout=1800)
    line = next((l for l in reversed(proc.stdout.splitlines()) if l.startswith(MARK)), None)
    if line is None:
        tail = (proc.stderr.strip().splitlines() or proc.stdout.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"{tool} child exited {proc.returncode}: {tail[:300]}")
    d = json.loads(line[len(MARK):])
    if not d.get("ok"):
        raise RuntimeError(f"{tool}: {d.get('error')}")
    if d["steps"] != steps:
        raise RuntimeError(f"{tool} took {d['steps']} steps, not {steps}")
    return d


def run_external(tool: str, ssp: Path, steps: int, pin: Optional[int]) -> Run:
    d = run_child(tool, ssp, steps, "time", pin)
    return Run(d["wall"], d["cpu"], d["steps"])


def max_rel_diff(x: Sequence[float], ref: Sequence[float]) -> float:
    n = min(len(x), len(ref))
    if n == 0:
        return float("nan")
    scale = max(abs(v) for v in ref[:n]) or 1.0
    return max(abs(a - b) for a, b in zip(x[:n], ref[:n])) / scale


def run_variants(variants: List[Variant], repeat: int, also: Sequence[Callable[[], None]] = ()) -> None:
    """Every variant ``repeat`` times, interleaved; ``also``: more measurements made once per repetition."""
    for r in range(repeat):
        for v in variants:
            if v.error:
                continue
            try:
                v.runs.append(v.fn())
            except Exception as e:  # a tool failing must not stop the benchmark
                v.error = f"{type(e).__name__}: {e}"
        for fn in also:
            fn()
        print(f"  repetition {r + 1}/{repeat} done", flush=True)
    for v in variants:
        if v.trace is not None and not v.error:
            try:
                v.x = v.trace()
            except Exception as e:
                v.error = f"trace run failed: {type(e).__name__}: {e}"


@dataclass
class System:
    variants: List[Variant]
    roles: Dict[str, Variant]  # py_linear, py_nonlinear, py_numpy, native_gs, native_j, native_j1, <tool>, <tool>_1
    steps: int
    numpy_steps: int
    parts: Dict[str, Dict[str, tuple]] = field(default_factory=dict)  # breakdown(): {component: {call: (wall, CPU)}}


def bench_system(built: Built, steps: int, repeat: int, calls: int) -> System:
    pin = X.pin_cpu()
    D, N, nssd = built.default, built.native.path, built.native.ssd_name
    nl = {"plant.solver.mode": "nonlinear"}
    n_np = max(100, steps // NUMPY_SYSTEM_SLOWDOWN)
    R: Dict[str, Variant] = {}
    R["py_linear"] = Variant("ours, Python FMUs, plant linear", lambda: run_cosim(D, steps, "gauss-seidel"), "GS")
    R["py_nonlinear"] = Variant(
        "ours, Python FMUs, plant nonlinear (compiled core)",
        lambda: run_cosim(D, steps, "gauss-seidel", start_values=nl, expect="compiled C"), "GS",
        trace=lambda: trace_cosim(D, steps, "gauss-seidel", start_values=nl))
    R["py_numpy"] = Variant(
        f"ours, Python FMUs, plant nonlinear numpy (before), {n_np} steps",
        lambda: run_cosim(built.numpy_folder, n_np, "gauss-seidel", start_values=nl, expect="numpy"), "GS",
        trace=lambda: trace_cosim(built.numpy_folder, n_np, "gauss-seidel", start_values=nl), ref=R["py_nonlinear"])
    R["native_gs"] = Variant("ours, native plant + controller", lambda: run_cosim(N, steps, "gauss-seidel", nssd),
                             "GS", trace=lambda: trace_cosim(N, steps, "gauss-seidel", nssd), ref=R["py_nonlinear"])
    R["native_raw"] = Variant("floor: the raw FMI calls of our loop alone, native", lambda: run_raw(N, steps, nssd),
                              "GS", ours=None)
    R["native_j"] = Variant("ours, native plant + controller", lambda: run_cosim(N, steps, "jacobi", nssd), "Jacobi",
                            trace=lambda: trace_cosim(N, steps, "jacobi", nssd))
    for k in ("py_linear", "py_nonlinear", "py_numpy", "native_gs", "native_raw"):
        R[k].ours = R["native_gs"]
    R["native_j"].ours = R["native_j"]
    if pin is not None:
        R["native_j1"] = Variant("ours, native plant + controller, 1 CPU",
                                 lambda: run_cosim(N, steps, "jacobi", nssd, pin=pin), "Jacobi", cpus="1")
        R["native_j1"].ours = R["native_j1"]
    other = built.native_other
    for tool in X.TOOLS:
        label = X.label(tool) + (", no observer" if tool == "libcosim" else "")
        why = X.availability(tool)
        free = Variant(f"{label}, native plant + controller",
                       (lambda tool=tool: run_external(tool, other, steps, None)), "Jacobi",
                       trace=(lambda tool=tool: run_child(tool, other, steps, "trace", None)["x"]),
                       ref=R["native_j"], ours=R["native_j"])
        if pin is not None:
            R[tool + "_1"] = Variant(f"{label}, native plant + controller, 1 CPU",
                                     (lambda tool=tool: run_external(tool, other, steps, pin)), "Jacobi", cpus="1",
                                     twin=free, ref=R["native_j"], ours=R.get("native_j1"))
        R[tool] = free
        for k in (tool, tool + "_1"):
            if why and k in R:
                R[k].error = why
    order = ["py_linear", "py_nonlinear", "py_numpy", "native_gs", "native_raw", "native_j", "native_j1"] + [
        k for t in X.TOOLS for k in (t + "_1", t)]
    variants = [R[k] for k in order if k in R]
    print(f"system: {len(variants)} variants x {repeat} repetitions of {steps} steps of {H * 1e3:g} ms "
          f"(numpy plant: {n_np} steps) ...", flush=True)
    samples: Dict[str, Dict[str, List[tuple]]] = {}

    def parts_once():
        try:
            for comp, d in breakdown(built.native, calls).items():
                for k, v in d.items():
                    samples.setdefault(comp, {}).setdefault(k, []).append(v)
        except Exception as e:
            print(f"  the per-call breakdown failed: {type(e).__name__}: {e}")

    run_variants(variants, repeat, [parts_once])
    parts = {c: {k: (median([a for a, _ in v]), median([b for _, b in v])) for k, v in d.items()}
             for c, d in samples.items()}
    return System(variants, R, steps, n_np, parts)


def print_system(system: System, repeat: int) -> None:
    variants = system.variants
    print()
    print(f"SYSTEM: the default system (plant + LADRC + excitation, 42 connections), {system.steps} steps of "
          f"{H * 1e3:g} ms, no recorder; median of {repeat} runs, interleaved. Native = ssp/native.ssd: "
          "StewartPlatformNative + LADRCNative (C), BaseExcitation still Python.\n"
          "us/step = wall time of the stepping; CPU = process CPU time per step (all threads); RTF = real-time "
          "factor, 0.5 ms / wall per step;\nx native = over our master on the native system with the same scheme "
          "(1 CPU rows: ours pinned too), wall and (CPU);\npayload x = max |x - x_ref| / max |x_ref| over "
          "every step of an untimed run (1 CPU rows: the same tool's unpinned run).")
    w = max(len(v.name) for v in variants) + 1
    print(f"{'variant':{w}s} {'scheme':7s} {'us/step':>8s} {'CPU us':>7s} {'RTF':>6s} {'x native':>8s} "
          f"{'(CPU)':>6s}  payload x vs reference")
    for v in variants:
        if not v.runs:
            print(f"{v.name:{w}s} {v.scheme:7s} {'-':>8s} {'-':>7s} {'-':>6s} {'-':>8s} {'-':>6s}  not run: {v.error}")
            continue
        ok = v.ours is not None and bool(v.ours.runs)
        ratio = v.wall / v.ours.wall if ok else float("nan")
        ratio_cpu = v.cpu / v.ours.cpu if ok else float("nan")
        x = v.trace_x
        if v.ref is None:
            agree = "(reference)" if v.x is not None else ("same package and scheme as the unpinned row"
                                                           if v.cpus == "1" else "")
        elif x is None or v.ref.x is None:
            agree = "no trace: " + (v.error or v.ref.error or "?")
        else:
            d = max_rel_diff(x, v.ref.x)
            agree = f"{d:.1e} vs '{v.ref.name}' ({v.ref.scheme}" + (
                f", first {len(x)} steps" if len(x) < len(v.ref.x) else "") + ")"
            if v.twin is not None and v.x is None:
                agree += " [unpinned run]"
        print(f"{v.name:{w}s} {v.scheme:7s} {fmt(v.wall * 1e6, 1):>8s} {fmt(v.cpu * 1e6, 1):>7s} "
              f"{fmt(H / v.wall, 1):>6s} {fmt(ratio):>8s} {fmt(ratio_cpu):>6s}  {agree}"
              + (f"  [{v.error}]" if v.error else ""))


# --------------------------------------------------------------------------- 3. ratios, where the time goes
def breakdown(native: object, calls: int) -> Dict[str, Dict[str, tuple]]:
    """Each FMI call of our master's step on the native system, timed alone with the master's own arguments.

    Returns ``{component: {call: (wall us, CPU us)}}``, one loop of ``calls`` calls each.
    """
    from cosim import Simulation

    sim = Simulation(native.path, ssd_name=native.ssd_name, step_size=H, record=False)
    out: Dict[str, Dict[str, List[tuple]]] = {}

    def timed(d, key, loop):
        w0, c0 = time.perf_counter(), time.thread_time()
        loop()
        w1, c1 = time.perf_counter(), time.thread_time()
        d.setdefault(key, []).append(((w1 - w0) / calls * 1e6, (c1 - c0) / calls * 1e6))

    try:
        sim.initialize()
        sim.advance(200)
        k0 = sim.step_index
        take = sim._bus.take
        for p in sim._step_ports:
            fns, d = p.instance.functions, out.setdefault(p.instance.name, {})
            if p.set_args is not None:
                def sets(set_real=fns["fmi2SetReal"], args=p.set_args, src=p.real_in_src, buf=p.real_in_buf):
                    for _ in range(calls):
                        if src is not None:
                            take(src, out=buf, mode="clip")
                        set_real(*args)
                timed(d, "gather + setReal", sets)

            def steps(do_step=fns["fmi2DoStep"], comp=p.comp, k0=k0):
                for k in range(k0, k0 + calls):
                    do_step(comp, k * H, H, 1)
            timed(d, "doStep", steps)
            if p.get_args is not None:
                def gets(get_real=fns["fmi2GetReal"], args=p.get_args):
                    for _ in range(calls):
                        get_real(*args)
                timed(d, "getReal", gets)
    finally:
        sim.close()
    return {c: {k: v[0] for k, v in d.items()} for c, d in out.items()}


def print_ratios(cases: Optional[Dict[str, Case]], system: Optional[System]) -> None:
    print()
    print("RATIOS (numbers of this run; doStep: fmpy CPU time per call and the C host's median per call):")
    nums = {k: dostep_numbers(c) for k, c in cases.items()} if cases else {}
    keys = list(cases) if cases else []
    if cases:
        floor, lin, npy, comp, nat, ladrc, ladrcn, exc = (nums[k] for k in keys[:8])

        def both(a, b, what):
            line = f"  {what}: {a['fmpy_doStep_cpu'] / b['fmpy_doStep_cpu']:.1f}x (fmpy)"
            if "c_doStep_median" in a and "c_doStep_median" in b:
                line += f", {a['c_doStep_median'] / b['c_doStep_median']:.1f}x (C host)"
            print(line)

        both(npy, comp, "plant nonlinear doStep, numpy (before) / compiled core (after)")
        both(comp, nat, "plant nonlinear doStep, Python FMU with compiled core / native FMU")
        both(nat, floor, "native plant doStep / empty C FMU (floor)")
        both(lin, nat, "Python plant linear doStep / native plant (nonlinear)")
        both(ladrc, ladrcn, "controller doStep, Python / native")
        both(ladrcn, floor, "native controller doStep / floor")
        print(f"  one raw ctypes call from Python into the empty C FMU: doStep {floor['fmpy_doStep_cpu']:.2f} us "
              f"(CPU), setReal(1) {floor['fmpy_setReal']:.2f} us, getReal(1) {floor['fmpy_getReal']:.2f} us"
              + (f"; from C: {floor['c_doStep_median']:.3f} / {floor['c_setReal']:.3f} / {floor['c_getReal']:.3f} us "
                 "(each timed with clock_gettime)" if "c_doStep_median" in floor else ""))
    R = {k: v for k, v in system.roles.items() if v.runs} if system else {}

    def ratio(a, b, what):
        if a in R and b in R:
            print(f"  {what}: {R[a].wall / R[b].wall:.2f}x (wall), {R[a].cpu / R[b].cpu:.2f}x (CPU)")

    ratio("py_linear", "native_gs", "system step, Python FMUs (plant linear) / native (Gauss-Seidel)")
    ratio("py_nonlinear", "native_gs", "system step, Python FMUs (plant nonlinear, compiled) / native")
    ratio("py_numpy", "py_nonlinear", "system step, plant nonlinear numpy (before) / compiled (after)")
    ratio("native_gs", "native_raw", "our master / its FMI calls alone (native system, Gauss-Seidel)")
    for tool in X.TOOLS:
        ratio("native_j1", tool + "_1", f"our master / {X.label(tool)}, native system, Jacobi, both on 1 CPU")
        ratio("native_j", tool, f"our master / {X.label(tool)}, native system, Jacobi, all CPUs")
    parts = system.parts if system else None
    if not parts:
        return
    nat, natj1, ecos1 = R.get("native_gs"), R.get("native_j1"), R.get("ecos_1")
    print()
    print("WHERE THE TIME GOES in one step of our master on the native system: each FMI call of the step timed "
          "alone (once per repetition\nof the system table, interleaved with it), through fmpy's ctypes functions "
          "with the master's own arguments (us per call, median; wall / CPU of this thread):")
    tw = tc = 0.0
    for comp, d in parts.items():
        sw, sc = sum(a for a, _ in d.values()), sum(b for _, b in d.values())
        tw, tc = tw + sw, tc + sc
        print(f"  {comp:11s} " + ", ".join(f"{k} {a:.2f} / {b:.2f}" for k, (a, b) in d.items())
              + f"  = {sw:.2f} / {sc:.2f}")
    print(f"  all FMI calls of a step: {tw:.2f} / {tc:.2f} us")
    raw = R.get("native_raw")
    if nat and raw:
        more = raw.cpu * 1e6 > 1.1 * tc
        print(f"  the same calls in a bare loop (the 'floor' row: our loop's calls with no master logic): "
              f"{raw.wall * 1e6:.2f} / {raw.cpu * 1e6:.2f} us per step" + (
                  " (more than the calls timed one by one: one after the other they share caches and branch "
                  "predictors with three FMUs and the interpreter)" if more else ""))
        own_w, own_c = (nat.wall - raw.wall) * 1e6, (nat.cpu - raw.cpu) * 1e6
        print(f"  our master's Gauss-Seidel step: {nat.wall * 1e6:.2f} / {nat.cpu * 1e6:.2f} us, so the master's own "
              f"work (time arithmetic, status checks, unpacking) is {own_w:.2f} / {own_c:.2f} us per step" + (
                  ": within the noise of this machine, i.e. the step is its FMI calls" if abs(own_c) < 0.1 * nat.cpu
                  * 1e6 else ""))
    host = {"plant": nums.get(keys[4]) if keys else None, "controller": nums.get(keys[6]) if keys else None,
            "excitation": nums.get(keys[7]) if keys else None}
    if all(h is not None and "c_doStep_median" in h for h in host.values()):
        def finite(h, key):
            v = h.get(key, float("nan"))
            return v if v == v else 0.0

        work = sum(finite(h, "c_doStep_median") + finite(h, "c_setReal") + finite(h, "c_getReal")
                   for h in host.values())
        print(f"  the same calls made from C (the C host's numbers): {work:.2f} us per step; so crossing from "
              f"Python into the FMUs through ctypes costs about {tc - work:.2f} us per step "
              f"({(tc - work) / 8:.2f} us for each of the 8 calls)")
        if ecos1:
            print(f"  ecospy (1 CPU, Jacobi): {ecos1.wall * 1e6:.2f} / {ecos1.cpu * 1e6:.2f} us per step, of which "
                  f"about {work:.2f} us are the same calls; its own work about {ecos1.cpu * 1e6 - work:.2f} us (CPU)")
    if nat and ecos1:
        ours = natj1 or nat
        behind_wall, behind_cpu = ours.wall > ecos1.wall, ours.cpu > ecos1.cpu
        verdict = ("BEHIND ecospy" if behind_wall and behind_cpu else "ahead of ecospy" if not (behind_wall or
                   behind_cpu) else "level with ecospy (behind in one of wall / CPU, ahead in the other)")
        print(f"  our master ({ours.name}, {ours.scheme}): {ours.wall * 1e6:.2f} / {ours.cpu * 1e6:.2f} us per step: "
              f"{verdict}.")
        if behind_wall or behind_cpu:
            print("  Why: with native FMUs the FMUs' own work is a few microseconds; every call from Python pays the "
                  "ctypes crossing (argument conversion, releasing and retaking the GIL), which ecos, calling from "
                  "C++, does not pay; and the excitation FMU is still Python (its doStep and getReal run the "
                  "interpreter, from any host).")


# --------------------------------------------------------------------------- child: libcosimpy / ecospy
def _child_ecos(spec: dict) -> dict:
    from ecospy import EcosLib, EcosSimulation

    EcosLib.set_log_level("err")
    sim = EcosSimulation(ssp_path=spec["ssp"], step_size=spec["h"])
    if not sim.init(parameter_set="default"):  # the bound sets of our SSP are all named 'default'
        return {"ok": False, "error": "init failed: " + EcosLib.get_last_error()}
    n = spec["steps"]
    if spec["mode"] == "trace":
        xs, t = [], 0.0
        for _ in range(n):
            t = sim.step(1)
            xs.append(sim.get_real("plant::payload.pose[1]"))
        return {"ok": True, "steps": round(t / spec["h"]), "x": xs}
    w0, c0 = time.perf_counter(), time.process_time()
    t = sim.step(n)
    w1, c1 = time.perf_counter(), time.process_time()
    return {"ok": True, "wall": (w1 - w0) / n, "cpu": (c1 - c0) / n, "steps": round(t / spec["h"])}


def _child_libcosim(spec: dict) -> dict:
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    h_ns = round(spec["h"] * 1e9)
    try:
        ex = CosimExecution.from_ssp_file(spec["ssp"], step_size=h_ns)
    except AssertionError:
        return {"ok": False, "error": get_last_error_message() or "cannot create the execution"}
    n = spec["steps"]
    if spec["mode"] == "trace":
        slaves = {s.name.decode(): s.index for s in ex.slave_infos()}
        idx = slaves["plant"]
        ref = next(v.reference for v in ex.slave_variables(idx) if v.name.decode() == "payload.pose[1]"
                   and v.type == CosimVariableType.REAL.value)
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        xs = []
        for _ in range(n):
            if not ex.step(1):
                return {"ok": False, "error": "step failed: " + get_last_error_message()}
            xs.append(obs.last_real_values(idx, [ref])[0])
        return {"ok": True, "steps": round(ex.status().current_time / h_ns), "x": xs}
    if not ex.step(1):  # initializes (and takes the first step), untimed
        return {"ok": False, "error": "first step failed: " + get_last_error_message()}
    w0, c0 = time.perf_counter(), time.process_time()
    ok = ex.step(n - 1)
    w1, c1 = time.perf_counter(), time.process_time()
    if not ok:
        return {"ok": False, "error": "stepping failed: " + get_last_error_message()}
    return {"ok": True, "wall": (w1 - w0) / (n - 1), "cpu": (c1 - c0) / (n - 1),
            "steps": round(ex.status().current_time / h_ns)}


def _child(spec: dict) -> None:
    if spec.get("pin") is not None:
        os.sched_setaffinity(0, {int(spec["pin"])})  # before the tool starts any thread
    try:
        result = (_child_libcosim if spec["tool"] == "libcosim" else _child_ecos)(spec)
    except Exception as e:  # report, never hang the parent
        result = {"ok": False, "error": f"{type(e).__name__}: {e}"}
    sys.stdout.write(MARK + json.dumps(result) + "\n")
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # skip the tools' native teardown


# --------------------------------------------------------------------------- main
def cpu_sample():
    """(all jiffies, busy jiffies, steal jiffies) from /proc/stat and this process's + children's CPU seconds."""
    import resource

    own = sum(getattr(resource.getrusage(who), f) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
              for f in ("ru_utime", "ru_stime"))
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
        return sum(v[:8]), v[0] + v[1] + v[2] + v[5] + v[6], v[7], own
    except (OSError, IndexError, ValueError):
        return None, None, None, own


def machine_line() -> str:
    import datetime
    import platform

    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return (f"{datetime.datetime.now().isoformat(timespec='seconds')}; Python {platform.python_version()} on "
            f"{platform.machine()}, {os.cpu_count()} CPUs; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
            f"fmpy {X.version('fmpy')}, numpy {X.version('numpy')}, libcosimpy {X.version('libcosimpy')}, "
            f"ecospy {X.version('ecospy')}")


def load_note(a, b) -> str:
    """What other processes (and the hypervisor) took of the machine while this benchmark ran."""
    if a[0] is None or b[0] is None or b[0] <= a[0]:
        return ""
    total = b[0] - a[0]
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    others = (b[1] - a[1]) - (b[3] - a[3]) * tick
    return (f"while it ran: other processes used {100 * max(0.0, others) / total:.0f}% of all CPUs, the "
            f"hypervisor stole {100 * (b[2] - a[2]) / total:.0f}% (numbers from /proc/stat)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="system steps per run (default 20000)")
    ap.add_argument("--calls", type=int, default=20000, help="doStep calls per run (default 20000)")
    ap.add_argument("--repeat", type=int, default=5, help="repetitions; the median counts (default 5)")
    ap.add_argument("--quick", action="store_true", help="4000 steps and calls, 3 repetitions")
    ap.add_argument("--no-c-host", action="store_true", help="skip the C host measurements")
    ap.add_argument("--only", choices=("dostep", "system"), help="one of the two tables")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.calls, args.repeat = min(args.steps, 4000), min(args.calls, 4000), min(args.repeat, 3)
    print("bench_native: " + machine_line())
    sample0 = cpu_sample()
    with tempfile.TemporaryDirectory(prefix="bench_native_") as tmp:
        work = Path(tmp)
        t0 = time.perf_counter()
        print("building the FMUs (Python and native), the empty C FMU and the packages ...", flush=True)
        built = build_everything(work)
        print(f"  built in {time.perf_counter() - t0:.0f} s", flush=True)
        cases = system = None
        if args.only in (None, "dostep"):
            cases = bench_dostep(built, work, args.calls, args.repeat, not args.no_c_host)
            print_dostep(cases, args.calls, args.repeat)
            print()
        if args.only in (None, "system"):
            system = bench_system(built, args.steps, args.repeat, args.calls)
            print_system(system, args.repeat)
        print_ratios(cases, system)
        print()
        print(f"[bench_native: {time.perf_counter() - t0:.0f} s; {load_note(sample0, cpu_sample())}; load average "
              f"now {os.getloadavg()[0]:.2f}]")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--child":
        _child(json.loads(sys.argv[2]))
    else:
        import faulthandler

        faulthandler.enable()
        main()
