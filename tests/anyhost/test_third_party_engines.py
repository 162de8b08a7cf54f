"""Third-party co-simulation engines run our packed SSP from C and agree with our master.

Two C programs in ``tests/hosts`` load ``StewartIsolation.ssp`` (the default system as
:func:`stewart_cosim.system.default_ssp` packs it) through an engine's public C library, step
it one communication step at a time and write the payload motion
``plant.payload.pose[1..6]`` (and ``excitation.base.pose[1]``) after every step to a
CSV file:

- ``libcosimc_run.c``: libcosim (OSP) through ``libcosimc.so`` from the libcosimpy
  wheel (``cosim_ssp_fixed_step_execution_create``, a last-value observer, value
  references looked up by name with ``cosim_slave_get_variables``);
- ``libecosc_run.c``: ecos through ``libecosc.so`` from the ecospy wheel
  (``ecos_simulation_create_from_ssp``, ``ecos_simulation_init`` with the parameter
  set ``default``, ``ecos_simulation_get_real("plant::payload.pose[1]")``).

Each is compiled here (``cc -O2 -Wall -Wextra -Werror``) and run as a child process
with an **empty environment** (``env={}``, the binary by absolute path): our FMUs
must load in any C process. (ecos's child gets ``TMPDIR``, a folder of the test: ecos
0.7.2 leaves the SSP it extracts in the temporary folder.) Both engines are Jacobi masters; they are compared with
our master's Jacobi run of the same package (``cosim.simulate_ssp(...,
scheme="jacobi")``) and libcosimc's run with libcosimpy's (the same library driven
from Python, in a child process). The criterion: max |difference| <= 1e-12 of the
signal's max |value|.

What the comparison shows (measured with the default system, 4000 steps of 0.5 ms):

- **Time alignment.** Neither C API can read values before the first step (libcosim
  initializes in the first ``cosim_execution_step``), so row k of an engine holds the
  values after step k, at t_(k+1); our master's result starts with the values at
  t_0 = 0. The engine's rows are compared with ours from row 1 on; the test shows
  the alignment is exact (libcosim's observer time equals our recorded time, bit for
  bit) and that the one-step-shifted comparison is off by several percent.
- **libcosim at 2 kHz: ~1.2e-14, not bit for bit**, because libcosim and our master
  pass the time to the FMUs differently. libcosim keeps integer nanoseconds and gives
  ``fmi2DoStep`` the communication point t_k = k h and the step
  ``h_k = double(t_(k+1)) - double(t_k)`` (libcosim's ``to_double_duration``), which
  differs from 0.0005 by an ulp in 3992 of the 4000 steps; our master passes
  h = 0.0005 every step. Our excitation FMU outputs its signal at t + h, so in
  libcosim it is evaluated exactly at t_(k+1) and in ours at fl(t_k + 0.0005), one
  ulp off in 1020 steps (the test checks both bit for bit); the plant discretizes
  with the h it is given. With a step that is exact both in ns and in binary
  (1/512 s) libcosim and our master agree bit for bit.
- **libcosimpy = libcosimc**: the same library and calls; bit for bit.
- **ecos at 2 kHz: ~1e-11, more than 1e-12, entirely from its clock.** ecos keeps
  time as a double and adds the step each time (t = 1.9999999999998352 after 4000
  steps), so the excitation is evaluated up to 1.6e-13 s off the exact grid; with the
  60.6 rad/s sine that moves the payload by omega * 1.6e-13 = 1e-11 of its amplitude.
  The test checks that ecos's time is exactly that running sum, that ecos's
  excitation output is the sine at exactly that clock, bit for bit, and bounds the
  payload difference by 1e-12 + 2 omega max|clock error|. With the dyadic step
  (1/512 s, where the running sum is exact) ecos and our master agree bit for bit.
- **Parameter bindings.** libcosim applies each component's binding (its C API cannot
  name a parameter set: it applies its default one, the first binding of each
  component; our SSD has one per component); ecos applies only the bindings whose
  ParameterSet has the name given to ``ecos_simulation_init`` (``default`` here;
  with no name, or a name that does not exist, it silently applies none: the
  excitation FMU's default signal is ``none``, so the payload would not move). A
  non-zero excitation therefore proves the binding was applied, and the 1/512 s
  package (its controller binding changed to ``sample_period = 1/512`` and
  omega_o = omega_c = 100 rad/s, stable at 512 Hz) runs only if the changed
  binding is applied: otherwise the controller refuses the first step.
- **Symmetry.** The default excitation moves the base along x: the payload moves in
  x (pose[1]) and pitch (pose[5]); pose[2], [3], [4], [6] are 1e-21 of rounding
  noise. Those are compared on the scale of the translation or rotation that moves
  (for the components that move, the scale is their own max |value|).

Development aid, off by default (``tests/anyhost/conftest.py``): with
``STEWART_ANYHOST_PRELOAD=/path/to/libpython3.X.so`` the C programs get
``LD_PRELOAD``, ``PYTHONHOME`` and ``PYTHONPATH``, for FMUs whose binary needs an
interpreter in the process (pythonfmu 0.7.0's); a program that fails at exit still
fails its test. Skipped without a C compiler, without libcosimpy (libcosim tests) or
without ecospy and the tbb wheel's ``libtbb.so.12`` (ecos tests): ``pip install -r
benchmarks/requirements.txt``.
"""
from __future__ import annotations

import csv
import importlib.util
import json
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
HOSTS = HERE.parent / "hosts"

POSE = [f"plant.payload.pose[{i}]" for i in range(1, 7)]
EXCITATION = "excitation.base.pose[1]"
RECORDED = [EXCITATION] + POSE
#: pose components of one unit: translations [m], rotations [rad]
FAMILIES = (POSE[:3], POSE[3:])
RTOL = 1e-12

#: the brief's run: 4000 steps of 0.5 ms (2 kHz)
H, H_NS, STEPS = 5e-4, 500_000, 4000
#: a step exact in integer ns and in binary: every engine's clock is then exact
H_EXACT, H_EXACT_NS, STEPS_EXACT = 1.0 / 512, 1_953_125, 1024
EXACT_BINDINGS = {"sample_period": H_EXACT, "omega_o": 100.0, "omega_c": 100.0}  # the controller's binding

TIMEOUT = 600.0

pytestmark = pytest.mark.fmu


# --------------------------------------------------------------------------- where things are
def _package_dir(module: str) -> Optional[Path]:
    """The folder of an installed package, without importing it (importing loads its native library)."""
    spec = importlib.util.find_spec(module)
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(list(spec.submodule_search_locations)[0]).resolve()


def _tbb_dir() -> Optional[Path]:
    """The folder holding the tbb wheel's ``libtbb.so.12`` (libecosc.so needs it), if any."""
    candidates: List[Path] = []
    try:
        from importlib import metadata

        candidates += [Path(f.locate()).parent for f in metadata.files("tbb") or () if f.name == "libtbb.so.12"]
    except Exception:
        pass
    candidates += [Path(sys.prefix) / "lib", Path(sys.base_prefix) / "lib"]
    for d in candidates:
        if (d / "libtbb.so.12").exists():
            return d.resolve()
    return None


def _host_env() -> Dict[str, str]:
    """The environment of the C programs: empty (unless the directory's development aid is on),
    with this process's ``GLIBC_TUNABLES`` if it has one (the libm code it runs, ``libm_env``)."""
    from anyhost_testkit import child_env, libm_env

    return {**child_env(), **libm_env()}


# --------------------------------------------------------------------------- building and running
def _compile(source: Path, exe: Path, link: Sequence[str]) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.skip("no C compiler (cc) on PATH")
    cmd = [cc, "-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(source), *link]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, f"compiling {source.name} failed:\n{' '.join(cmd)}\n{proc.stdout}{proc.stderr}"
    return exe


@pytest.fixture(scope="module")
def host_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("third_party_hosts")


@pytest.fixture(scope="module")
def libcosimc_run(host_dir) -> Path:
    """``libcosimc_run`` compiled against the libcosimpy wheel's libcosimc.so (found through its RUNPATH)."""
    pkg = _package_dir("libcosimpy")
    if pkg is None:
        pytest.skip("libcosimpy is not installed (pip install -r benchmarks/requirements.txt)")
    lib = pkg / "libcosimc"
    if not (lib / "libcosimc.so").exists():
        pytest.skip(f"libcosimpy has no {lib / 'libcosimc.so'}")
    return _compile(HOSTS / "libcosimc_run.c", host_dir / "libcosimc_run",
                    [f"-L{lib}", "-lcosimc", f"-Wl,-rpath,{lib}"])


@pytest.fixture(scope="module")
def libecosc_run(host_dir) -> Path:
    """``libecosc_run`` compiled against the ecospy wheel's libecosc.so.

    libecosc.so needs ``libtbb.so.12`` (the tbb wheel's, in ``<venv>/lib``), which its
    own RUNPATH (``$ORIGIN``) does not reach: the program carries both folders in a
    DT_RPATH (``--disable-new-dtags``), which, unlike DT_RUNPATH, also serves the
    dependencies of its libraries (``LD_DEBUG=libs`` shows libtbb.so.12 found
    through it). So it runs with an empty environment.
    """
    pkg = _package_dir("ecospy")
    if pkg is None:
        pytest.skip("ecospy is not installed (pip install -r benchmarks/requirements.txt)")
    lib = pkg / "binaries"
    if not (lib / "libecosc.so").exists():
        pytest.skip(f"ecospy has no {lib / 'libecosc.so'}")
    tbb = _tbb_dir()
    if tbb is None:
        pytest.skip("libtbb.so.12 not found (pip install tbb)")
    return _compile(HOSTS / "libecosc_run.c", host_dir / "libecosc_run",
                    [f"-L{lib}", "-lecosc", "-Wl,--disable-new-dtags", f"-Wl,-rpath,{lib}:{tbb}",
                     f"-Wl,-rpath-link,{tbb}"])


def _read_csv(path: Path) -> Dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    return {name: body[:, j].copy() for j, name in enumerate(header)}


def _run_host(exe: Path, args: Sequence[str], out: Path, steps: int, tmpdir: Optional[Path] = None
              ) -> Dict[str, np.ndarray]:
    """Run a C program with an empty environment, by absolute path; its CSV as columns.

    ``tmpdir``: the one variable then set, ``TMPDIR`` (ecos 0.7.2 leaves the SSP it
    extracts in the temporary folder; this keeps it out of /tmp).
    """
    env = _host_env()
    if tmpdir is not None:
        tmpdir.mkdir(parents=True, exist_ok=True)
        env["TMPDIR"] = str(tmpdir)
    t0 = time.perf_counter()
    proc = subprocess.run([str(exe), *map(str, args)], env=env, cwd=str(out.parent), capture_output=True,
                          text=True, timeout=TIMEOUT)
    elapsed = time.perf_counter() - t0
    if proc.returncode != 0:
        pytest.fail(f"{exe.name} exited {proc.returncode} (environment {env}):\n{proc.stderr[-3000:]}")
    table = _read_csv(out)
    assert len(table["time"]) == steps, f"{exe.name} wrote {len(table['time'])} rows, expected {steps}"
    print(f"{exe.name}: {steps} steps in {elapsed:.2f} s")
    return table


def _run_libcosimpy(ssp: Path, out: Path, step_ns: int, steps: int) -> Dict[str, np.ndarray]:
    """libcosimpy's run of the SSP, in a child Python process (this file run as a script)."""
    spec = {"ssp": str(ssp), "out": str(out), "step_ns": step_ns, "steps": steps, "read": RECORDED}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--libcosimpy-child", json.dumps(spec)],
                          capture_output=True, text=True, timeout=TIMEOUT)
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 0, f"the libcosimpy child exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    print(f"libcosimpy: {steps} steps in {elapsed:.2f} s")
    return _read_csv(out)


def _ours(ssp: Path, step: float, steps: int) -> Dict[str, np.ndarray]:
    """Our master's Jacobi run; rows at t_0 = 0, t_1, ..., t_steps."""
    import cosim

    t0 = time.perf_counter()
    res = cosim.simulate_ssp(ssp, stop_time=steps * step, step_size=step, scheme="jacobi", output=RECORDED)
    print(f"our master (Jacobi): {steps} steps in {time.perf_counter() - t0:.2f} s")
    assert len(res) == steps + 1
    return {name: np.asarray(res[name], dtype=float) for name in res.dtype.names}


# --------------------------------------------------------------------------- the packages
def _derived_ssp(src: Path, dst: Path, component: str, values: Dict[str, float]) -> Path:
    """A copy of the package ``src`` whose ``component``'s bound .ssv has the Real ``values`` changed."""
    from lxml import etree

    from cosim.ssp import NS, read_ssd

    comp = next(c for c in read_ssd(src).system.components if c.name == component)
    (binding,) = comp.parameter_bindings
    member = binding.source
    with zipfile.ZipFile(src) as z:
        members = {i.filename: z.read(i) for i in z.infolist()}
    root = etree.fromstring(members[member])
    todo = dict(values)
    for p in root.iter(f"{{{NS['ssv']}}}Parameter"):
        if p.get("name") in todo:
            real = p.find(f"{{{NS['ssv']}}}Real")
            real.set("value", repr(float(todo.pop(p.get("name")))))
    assert not todo, f"{member} has no Real parameters {sorted(todo)}"
    members[member] = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return dst


@pytest.fixture(scope="module")
def system(default_ssp) -> Path:
    """The default system, packed with freshly built FMUs (``tests/conftest.py``)."""
    return Path(default_ssp).resolve()


@pytest.fixture(scope="module")
def exact_step_system(system, host_dir) -> Path:
    """The default system with the controller bound to a 1/512 s sample period (and 100/100 rad/s)."""
    return _derived_ssp(system, host_dir / "StewartIsolation_1_512.ssp", "controller", EXACT_BINDINGS)


@pytest.fixture(scope="module")
def sine(system):
    """The sine along x the SSD binds to the excitation, as (signal, omega), or None if it binds another motion.

    The FMU writes ``signal.derivatives(t + h)[0]`` (a scalar call) into ``base.pose[1]``.
    """
    from cosim.ssp import binding_assignments, read_ssd
    from stewart_excitation.factory import make_signal

    bound = {a.variable: a.value for a in binding_assignments(read_ssd(system)) if a.component == "excitation"}
    if bound.get("signal") != "sine" or int(bound.get("axis", 1)) != 1 or "frequency" not in bound:
        return None
    signal = make_signal("sine", amplitude=float(bound.get("amplitude", 1e-4)), frequency=float(bound["frequency"]),
                         phase=float(bound.get("phase", 0.0)), start=float(bound.get("start_time", 0.0)))
    return signal, float(bound["frequency"])


# --------------------------------------------------------------------------- runs (once per module)
@pytest.fixture(scope="module")
def ours(system):
    return _ours(system, H, STEPS)


@pytest.fixture(scope="module")
def ours_exact(exact_step_system):
    return _ours(exact_step_system, H_EXACT, STEPS_EXACT)


@pytest.fixture(scope="module")
def libcosim(libcosimc_run, system, host_dir):
    out = host_dir / "libcosimc.csv"
    return _run_host(libcosimc_run, [system, out, STEPS, H_NS, *RECORDED], out, STEPS)


@pytest.fixture(scope="module")
def ecos(libecosc_run, system, host_dir):
    out = host_dir / "libecosc.csv"
    return _run_host(libecosc_run, [system, out, STEPS, repr(H), "default", *RECORDED], out, STEPS,
                     tmpdir=host_dir / "ecos_tmp")


# --------------------------------------------------------------------------- comparison
def _scales(ref: Dict[str, np.ndarray]) -> Dict[str, float]:
    """Per variable: the max |value| over the pose components of its unit (its own for the excitation)."""
    scales = {EXCITATION: float(np.max(np.abs(ref[EXCITATION])))}
    for family in FAMILIES:
        s = max(float(np.max(np.abs(ref[n]))) for n in family)
        scales.update({n: s for n in family})
    return scales


def _rel_diffs(ref: Dict[str, np.ndarray], other: Dict[str, np.ndarray], names=RECORDED) -> Dict[str, float]:
    scales = _scales(ref)
    return {n: float(np.max(np.abs(other[n] - ref[n]))) / scales[n] for n in names}


def _report(label: str, rel: Dict[str, float], equal: Dict[str, bool]) -> str:
    lines = [f"{label}: max |difference| / max |value|"]
    lines += [f"  {n:26s} {r:.3g}{'  (bit for bit)' if equal[n] else ''}" for n, r in rel.items()]
    return "\n".join(lines)


def _compare(label: str, ref: Dict[str, np.ndarray], other: Dict[str, np.ndarray], bound: float = RTOL,
             names=RECORDED) -> Dict[str, float]:
    rel = _rel_diffs(ref, other, names)
    equal = {n: bool(np.array_equal(ref[n], other[n])) for n in names}
    text = _report(label, rel, equal)
    print(text)
    bad = {n: r for n, r in rel.items() if not r <= bound}
    assert not bad, f"{text}\nover {bound:.3g}: {sorted(bad)}"
    return rel


def _engine_rows(ours: Dict[str, np.ndarray]) -> Dict[str, np.ndarray]:
    """Our rows after each step (t_1 ... t_n): an engine's row k is after its step k + 1."""
    return {n: v[1:] for n, v in ours.items()}


def _check_moves(ours: Dict[str, np.ndarray]) -> None:
    """The scenario is not trivially zero: the payload moves (in x and pitch, with the default system)."""
    peak = {n: float(np.max(np.abs(ours[n]))) for n in POSE}
    assert max(peak.values()) > 1e-7, f"the payload does not move: max |pose| {peak}"
    print("payload max |pose|: " + ", ".join(f"[{i + 1}] {peak[n]:.3g}" for i, n in enumerate(POSE)))


# --------------------------------------------------------------------------- libcosim
def test_libcosimc_matches_our_jacobi_master(libcosim, ours, sine):
    """libcosimc's run from C equals our Jacobi run within 1e-12, row k against our row k + 1."""
    _check_moves(ours)
    mine = _engine_rows(ours)
    # time alignment: libcosim's time after step k + 1 (integer ns, / 1e9) is our t_(k+1), bit for bit
    assert np.array_equal(libcosim["time"], mine["time"]), "libcosim's observer time is not our recorded time"
    _compare("libcosimc vs our Jacobi master (0.5 ms)", mine, libcosim)
    # ... and the alignment matters: one step shifted, the payload is off by percent
    shifted = {n: v[:-1] for n, v in ours.items()}
    off = _rel_diffs(shifted, libcosim, [POSE[0], POSE[4]])
    assert min(off.values()) > 1e-3, f"a one-step shift changes nothing? {off}"

    # Why not bit for bit: the times the FMUs are given. The excitation outputs its signal at
    # t + h: libcosim passes h_k = t_(k+1) - t_k (its to_double_duration), so t + h = t_(k+1) exactly;
    # our master passes h = 0.0005, so t + h = fl(t_k + 0.0005), an ulp off in some steps.
    if sine is None:
        return  # another excitation than a sine along x: the explanation below does not apply as written
    signal, _ = sine
    grid = [(k * H_NS) / 1e9 for k in range(STEPS + 1)]  # t_k as libcosim converts it: ns / 1e9, rounded once
    t_libcosim = [grid[k] + (grid[k + 1] - grid[k]) for k in range(STEPS)]  # t_k + h_k
    t_ours = [grid[k] + H for k in range(STEPS)]  # t_k + h
    at = lambda ts: np.array([float(signal.derivatives(t)[0]) for t in ts])  # noqa: E731 (scalar, as the FMU)
    assert np.array_equal(ours["time"], np.array(grid)), "our time grid is not k h rounded once"
    assert t_libcosim == grid[1:], "t_k + h_k is not t_(k+1)"  # the point of libcosim's to_double_duration
    assert np.array_equal(libcosim[EXCITATION], at(grid[1:])), "libcosim's excitation is not the sine at t_(k+1)"
    assert np.array_equal(mine[EXCITATION], at(t_ours)), "our excitation is not the sine at fl(t_k + h)"
    print(f"clock: fl(t_k + h) != t_(k+1) in {sum(a != b for a, b in zip(t_ours, grid[1:]))} of {STEPS} steps; "
          f"libcosim's step h_k = t_(k+1) - t_k != {H} in "
          f"{sum(grid[k + 1] - grid[k] != H for k in range(STEPS))} of {STEPS}")


def test_libcosimc_matches_libcosimpy(libcosim, system, host_dir):
    """The C program and libcosimpy drive the same library the same way."""
    py = _run_libcosimpy(system, host_dir / "libcosimpy.csv", H_NS, STEPS)
    assert np.array_equal(py["time"], libcosim["time"])
    _compare("libcosimc vs libcosimpy (0.5 ms)", py, libcosim)


def test_libcosimc_at_an_exact_step_matches_our_master(libcosimc_run, exact_step_system, ours_exact, host_dir):
    """With h = 1/512 s (1953125 ns, exact in binary) libcosim and our master give the FMUs the same times."""
    out = host_dir / "libcosimc_1_512.csv"
    run = _run_host(libcosimc_run, [exact_step_system, out, STEPS_EXACT, H_EXACT_NS, *RECORDED], out, STEPS_EXACT)
    mine = _engine_rows(ours_exact)
    assert np.array_equal(run["time"], mine["time"])
    _check_moves(mine)
    _compare("libcosimc vs our Jacobi master (1/512 s)", mine, run)



# --------------------------------------------------------------------------- the native system
@pytest.fixture(scope="module")
def native_exact_system(host_dir) -> Path:
    """``ssp/native.ssd`` (native plant, controller and excitation) packed as the package's SystemStructure.ssd
    (libcosim and ecos read that one), with the controller bound to the exact step of :data:`EXACT_BINDINGS`."""
    from stewart_cosim.native_fmus import build_native_fmu
    from cosim.ssp import pack_ssp
    from stewart_cosim.system import SSP_SOURCE

    fmus = host_dir / "native_fmus"
    files = {"SystemStructure.ssd": SSP_SOURCE / "native.ssd",
             "resources/StewartPlatformNative.fmu": build_native_fmu("StewartPlatformNative", fmus),
             "resources/LADRCNative.fmu": build_native_fmu("LADRCNative", fmus),
             "resources/BaseExcitationNative.fmu": build_native_fmu("BaseExcitationNative", fmus)}
    files.update({p.relative_to(SSP_SOURCE).as_posix(): p for p in SSP_SOURCE.rglob("*.ssv")})
    packed = pack_ssp(host_dir / "StewartIsolation_native.ssp", files=files)
    return _derived_ssp(packed, host_dir / "StewartIsolation_native_1_512.ssp", "controller", EXACT_BINDINGS)


@pytest.mark.parametrize("engine", ["libcosimc", "libecosc"])
def test_the_native_system_runs_in_the_engines_c_libraries(engine, native_exact_system, libcosimc_run, libecosc_run,
                                                           host_dir):
    """The native plant, controller and excitation (no Python at all) in libcosim and ecos from C, at the exact step:
    equal to our Jacobi run within 1e-12."""
    out = host_dir / f"{engine}_native.csv"
    if engine == "libcosimc":
        run = _run_host(libcosimc_run, [native_exact_system, out, STEPS_EXACT, H_EXACT_NS, *RECORDED], out,
                        STEPS_EXACT)
    else:
        run = _run_host(libecosc_run, [native_exact_system, out, STEPS_EXACT, repr(H_EXACT), "default", *RECORDED],
                        out, STEPS_EXACT, tmpdir=host_dir / "ecos_tmp")
    mine = _engine_rows(_ours(native_exact_system, H_EXACT, STEPS_EXACT))
    assert np.array_equal(run["time"], mine["time"])
    _check_moves(mine)
    _compare(f"{engine} vs our Jacobi master, native system (1/512 s)", mine, run)

# --------------------------------------------------------------------------- ecos
def test_libecosc_at_an_exact_step_matches_our_master(libecosc_run, exact_step_system, ours_exact, host_dir):
    """With h = 1/512 s ecos's running-sum clock is exact, and ecos equals our Jacobi run within 1e-12."""
    out = host_dir / "libecosc_1_512.csv"
    run = _run_host(libecosc_run, [exact_step_system, out, STEPS_EXACT, repr(H_EXACT), "default", *RECORDED],
                    out, STEPS_EXACT, tmpdir=host_dir / "ecos_tmp")
    mine = _engine_rows(ours_exact)
    assert np.array_equal(run["time"], mine["time"]), "ecos's clock at 1/512 s is not the exact grid"
    _check_moves(mine)
    _compare("libecosc vs our Jacobi master (1/512 s)", mine, run)


def test_libecosc_at_2khz_differs_from_our_master_only_by_its_clock(ecos, ours, sine):
    """ecos at 0.5 ms: its clock is a running sum of 0.0005; the FMUs see that time, and the payload follows.

    Not within 1e-12 (about 1e-11, measured): ecos's time drifts off the exact grid
    by up to 1.6e-13 s, and the 60.6 rad/s sine evaluated that far off moves
    everything by omega * 1.6e-13 of its amplitude. The test proves the clock is the
    whole story: the time is exactly the running sum, the excitation is exactly the
    sine at that clock, and the payload difference is within 1e-12 plus twice what
    the clock error explains.
    """
    if sine is None:
        pytest.skip("the default excitation is not a sine along x: no bound from the clock error")
    _check_moves(ours)
    mine = _engine_rows(ours)
    signal, omega = sine
    clock, t = [], 0.0
    for _ in range(STEPS):
        t += H
        clock.append(t)
    clock = np.array(clock)
    assert np.array_equal(ecos["time"], clock), "ecos's time is not the running sum of the step"
    before = np.concatenate([[0.0], clock[:-1]])
    at = np.array([float(signal.derivatives(float(tk) + H)[0]) for tk in before])
    assert np.array_equal(ecos[EXCITATION], at), "ecos's excitation is not the sine at ecos's clock + h"
    drift = float(np.max(np.abs(clock - mine["time"])))
    bound = RTOL + 2.0 * omega * drift
    print(f"ecos's clock: max |t_ecos - t_k| = {drift:.3g} s; omega * that = {omega * drift:.3g}; bound {bound:.3g}")
    _compare("libecosc vs our Jacobi master (0.5 ms; bound from ecos's clock)", mine, ecos, bound=bound)


# --------------------------------------------------------------------------- the libcosimpy child
def _libcosimpy_child(spec: dict) -> None:
    """Step the SSP one step at a time in libcosimpy; write the same CSV as ``libcosimc_run``."""
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    try:
        ex = CosimExecution.from_ssp_file(spec["ssp"], step_size=spec["step_ns"])
    except AssertionError:
        raise SystemExit("cannot create the execution: " + get_last_error_message())
    slaves = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = []
    for name in spec["read"]:
        comp, var = name.split(".", 1)
        v = next((v for v in ex.slave_variables(slaves[comp]) if v.name.decode() == var), None)
        if v is None or v.type != CosimVariableType.REAL.value:
            raise SystemExit(f"no Real variable {name}")
        refs.append((slaves[comp], v.reference))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    with open(spec["out"], "w") as f:
        f.write(",".join(["time", *spec["read"]]) + "\n")
        for k in range(spec["steps"]):
            if not ex.step(1):
                raise SystemExit(f"step {k + 1} failed: {get_last_error_message()}")
            t = ex.status().current_time / 1e9
            values = [obs.last_real_values(i, [r])[0] for i, r in refs]
            f.write(",".join("%.17g" % x for x in [t, *values]) + "\n")
    sys.stdout.flush()


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--libcosimpy-child":
        _libcosimpy_child(json.loads(sys.argv[2]))
    else:
        print(__doc__)
