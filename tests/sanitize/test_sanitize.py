"""The project's C under AddressSanitizer, UndefinedBehaviorSanitizer and valgrind (``-m sanitize``).

Not in the default run (``pyproject.toml``'s ``addopts`` exclude the marker); run it with
``python -m pytest -m sanitize`` (``tests/sanitize``; the README gives the duration).

What is built, into this session's temporary folder, with ``STEWART_COSIM_SANITIZE=address,undefined``
(:func:`cosim.fmi.compile.sanitize_flags`: ``-fsanitize=address,undefined -fno-omit-frame-pointer
-fno-sanitize-recover=all -g``): the native FMUs (FMI 2.0 co-simulation and model exchange,
FMI 3.0), the Python FMUs' pyfmu layer and their compiled cores, the stepping kernel, the
out-of-process proxy; the C hosts of ``tests/hosts`` with the same flags (a sanitized library
needs the sanitizer's runtime first in the process: the host brings it).

What runs, each host in a child with an empty environment but the sanitizers' options
(``halt_on_error=1``: the first report ends the child; leak detection at exit):

- ``fmi2_host`` replay (synthetic inputs on every Real input) and cycles, on the three native
  co-simulation FMUs and on the three Python FMUs;
- ``fmi2_host`` misuse on every co-simulation FMU the project builds (the four native ones,
  ``LADRCVendor`` too, and the three Python ones), told what their model descriptions say as
  ``tests/anyhost/test_host_misuse.py`` tells it (:func:`anyhost_testkit.misuse_args`): every
  refusal path of both FMI layers, states serialized and refused, instances freed in every state;
- ``fmi2_me_host`` replay, cycles and misuse on StewartPlatformNativeME, and on the bouncing
  ball (``tests/master/me_fmu``: state, time and step events);
- ``fmi3_host`` on the FMI 3.0 FMUs;
- ``fmi2_host`` replay and cycles on LADRCNative out of process (the sanitized shim in the
  host, the sanitized server in its child);
- the default native system stepped by the stepping kernel, in a Python child with the ASan
  runtime preloaded (``LD_PRELOAD``; leak detection off: a Python process is not meant to free
  what it holds at exit, the same reason as below);
- valgrind (``--leak-check=full --errors-for-leak-kinds=definite``, any error fails) on the
  plain, unsanitized hosts and native FMUs (replay, cycles and misuse), and on the proxy with its server
  (``--trace-children=yes``); skipped where valgrind is absent.

A test fails on any report in the child's stderr ("ERROR: AddressSanitizer",
"ERROR: LeakSanitizer", "runtime error:", valgrind's "ERROR SUMMARY" other than 0 errors)
and on any exit status but 0.

Not run: ``fmus/testing/crash_fmu.c``, the proxy tests' FMU that crashes on purpose (a
sanitizer would report the deliberate fault, which is what that FMU is for).

The Python FMUs' suppressions (:data:`LSAN_SUPPRESSIONS`): the pyfmu layer starts an
interpreter in the host's process and never finalizes it (FMI 2.0 has no point where it
could: another FMU of the process may use the same interpreter, and finalizing with numpy
and scipy loaded is not safe), so at exit every object that interpreter and its extension
modules hold looks leaked to LeakSanitizer. Leaks allocated from within libpython, the
extension modules (site-packages, lib-dynload) and the libcrypto that ``hashlib`` loads are
suppressed; a leak of the layer's own allocations (its stack starts in the FMU's binary)
is still reported.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np
import pytest

pytestmark = pytest.mark.sanitize

REPO = Path(__file__).resolve().parents[2]
HOSTS = REPO / "tests" / "hosts"
SANITIZERS = "address,undefined"
NATIVE_CS = ("StewartPlatformNative", "LADRCNative", "BaseExcitationNative")
#: the native LADRC with a vendor's names and units: one more co-simulation FMU for the misuse mode
VENDOR = "LADRCVendor"
PYTHON = ("StewartPlatform", "LADRC", "BaseExcitation")
ME = "StewartPlatformNativeME"
FMI3 = ("StewartPlatformNative3", "LADRCNative3")
STEP = 5e-4
#: any sanitizer report in a child's stderr
REPORT = re.compile(r"ERROR: (AddressSanitizer|LeakSanitizer)|runtime error:|SUMMARY: \w+Sanitizer")
#: the sanitizers' options of every child: the first report ends it with a non-zero status
ASAN_OPTIONS = "halt_on_error=1:abort_on_error=0:detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=1"
UBSAN_OPTIONS = "print_stacktrace=1:halt_on_error=1"
#: LeakSanitizer suppressions for the Python FMUs (see the module docstring for the reason)
LSAN_SUPPRESSIONS = """\
# The pyfmu layer's interpreter is never finalized: what it and its extension modules hold
# at exit is not freed, by design (tests/sanitize/test_sanitize.py explains why).
leak:libpython3
leak:site-packages
leak:lib-dynload
leak:libcrypto.so
"""


# --------------------------------------------------------------------------- building
class Built:
    """One set of binaries (sanitized or plain): extracted FMUs and compiled hosts."""

    def __init__(self, root: Path):
        self.root = root
        self.fmus: Dict[str, Path] = {}  #: model identifier -> extracted folder
        self.hosts: Dict[str, Path] = {}  #: host name -> executable
        self.build_dir = root / "build"

    def md(self, ident: str):
        from fmpy import read_model_description

        return read_model_description(str(self.fmus[ident] / "modelDescription.xml"), validate=False)


def _compile_hosts(out: Path, flags: Sequence[str]) -> Dict[str, Path]:
    from cosim.fmi.compile import FP_FLAGS, fmi_headers, find_compiler

    cc = find_compiler()
    out.mkdir(parents=True, exist_ok=True)
    hosts = {}
    for name, fmi in (("fmi2_host", "2"), ("fmi2_me_host", "2"), ("fmi3_host", "3")):
        exe = out / name
        cmd = [*cc.command, "-O2", "-std=c99", *FP_FLAGS, "-Wall", "-Wextra", "-Werror", *flags,
               f"-I{fmi_headers(fmi)}", str(HOSTS / f"{name}.c"), "-o", str(exe), "-ldl", "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        assert proc.returncode == 0, f"{' '.join(cmd)}\n{proc.stderr}"
        hosts[name] = exe
    return hosts


def _build(root: Path, sanitize: bool, python_fmus: bool) -> Built:
    """Build the FMUs, the hosts (and, sanitized, the kernel and the proxy) under ``root``."""
    from cosim.fmi.compile import SANITIZE_VARIABLE, CompilerNotFound, sanitize_flags
    from stewart_cosim.build import build_fmu
    from stewart_cosim.native_fmus import build_native_fmu

    sys.path.insert(0, str(REPO / "tests" / "master" / "me_fmu"))
    from build_ball import build_ball

    saved = os.environ.get(SANITIZE_VARIABLE)
    if sanitize:
        os.environ[SANITIZE_VARIABLE] = SANITIZERS
    else:
        os.environ.pop(SANITIZE_VARIABLE, None)
    built = Built(root)
    try:
        try:
            flags = sanitize_flags()
            built.hosts = _compile_hosts(root / "hosts", flags)
        except CompilerNotFound as e:
            pytest.skip(str(e))
        fmus = {n: build_native_fmu(n, built.build_dir / "fmus")
                for n in NATIVE_CS + (VENDOR, ME) + (FMI3 if sanitize else ())}
        if python_fmus:
            fmus.update({n: build_fmu(n, built.build_dir / "fmus") for n in PYTHON})
        fmus["BouncingBall"] = build_ball(built.build_dir / "ball", ("me",))
        for ident, fmu in fmus.items():
            with zipfile.ZipFile(fmu) as z:
                z.extractall(root / "x" / ident)
            built.fmus[ident] = root / "x" / ident
        from cosim.fmi.proxy import build_proxy

        built.proxy = build_proxy(root / "proxy")
        if sanitize:
            from cosim.master.kernel import build_kernel
            from stewart_cosim.system import SSP_SOURCE, runnable_ssp

            built.kernel = build_kernel(root / "kernel")
            # packed here: the child that preloads ASan must not import CasADi (the native FMUs'
            # generator), which dlopens with RTLD_DEEPBIND, refused under the sanitizer's runtime
            r = runnable_ssp(SSP_SOURCE / "native.ssd", build_dir=built.build_dir)
            built.native_system = (r.path, r.ssd_name)
    finally:
        if saved is None:
            os.environ.pop(SANITIZE_VARIABLE, None)
        else:
            os.environ[SANITIZE_VARIABLE] = saved
    return built


@pytest.fixture(scope="module")
def sanitized(tmp_path_factory) -> Built:
    built = _build(tmp_path_factory.mktemp("sanitized"), sanitize=True, python_fmus=True)
    lib = built.fmus["LADRCNative"] / "binaries" / "linux64" / "LADRCNative.so"
    needed = subprocess.run(["readelf", "-d", str(lib)], capture_output=True, text=True).stdout
    assert "libasan" in needed and "libubsan" in needed, f"{lib} is not sanitized:\n{needed}"
    (built.root / "lsan.supp").write_text(LSAN_SUPPRESSIONS)
    return built


@pytest.fixture(scope="module")
def plain(tmp_path_factory) -> Built:
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind is not installed (Debian/Ubuntu: apt-get install valgrind)")
    return _build(tmp_path_factory.mktemp("plain"), sanitize=False, python_fmus=False)


# --------------------------------------------------------------------------- running
def sanitizer_env(built: Built, python: bool = False) -> Dict[str, str]:
    env = {"ASAN_OPTIONS": ASAN_OPTIONS, "UBSAN_OPTIONS": UBSAN_OPTIONS}
    if python:
        env["LSAN_OPTIONS"] = f"suppressions={built.root / 'lsan.supp'}:print_suppressions=0"
    return env


def run_child(argv: Sequence, env: Dict[str, str], timeout: float = 900.0, cwd: Optional[Path] = None):
    argv = [str(a) for a in argv]
    t0 = time.perf_counter()
    proc = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=timeout, cwd=cwd)
    took = time.perf_counter() - t0
    cmd = " ".join(argv)
    context = (f"\n  command: {cmd[:600]}\n  environment: {env}\n  exit status: {proc.returncode}\n  "
               f"seconds: {took:.1f}\n  stdout: {proc.stdout[-1500:]}\n  stderr:\n{proc.stderr[-8000:]}")
    return proc, context


def assert_clean(proc, context: str) -> None:
    """Exit status 0 and no sanitizer report."""
    report = REPORT.search(proc.stderr)
    assert report is None, f"sanitizer report ({report.group(0)}):" + context
    assert proc.returncode == 0, context


def real_vars(md, causality: str) -> List:
    vs = [v for v in md.modelVariables if v.causality == causality and v.type == "Real"]
    return sorted(vs, key=lambda v: v.valueReference)


def input_csv(path: Path, md, n_steps: int, h: float = STEP) -> Path:
    """Every Real input driven: input i at step k is 1e-3 (i + 1) sin(2 pi 7 t_k) (inputs
    that a component reads in SI: forces [N], poses [m, rad]; small enough for every FMU)."""
    ins = real_vars(md, "input")
    t = np.arange(n_steps) * h
    with open(path, "w") as f:
        f.write(",".join(["time"] + [f"{v.valueReference}:{v.name}" for v in ins]) + "\n")
        for k in range(n_steps):
            row = [repr(float(k) * h)] + [repr(1e-3 * (i + 1) * float(np.sin(2 * np.pi * 7 * t[k])))
                                          for i in range(len(ins))]
            f.write(",".join(row) + "\n")
    return path


def cs_model(md) -> str:
    return md.coSimulation.modelIdentifier


def replay_argv(built: Built, ident: str, tmp: Path, n_steps: int, folder: Optional[Path] = None) -> List:
    md = built.md(ident)
    outs = ",".join(str(v.valueReference) for v in real_vars(md, "output"))
    return [built.hosts["fmi2_host"], "replay", folder or built.fmus[ident], cs_model(md), md.guid, repr(STEP),
            n_steps, input_csv(tmp / f"{ident}_in.csv", md, n_steps), tmp / f"{ident}_out.csv", outs]


def cycles_argv(built: Built, ident: str, cycles: int, steps: int, folder: Optional[Path] = None) -> List:
    md = built.md(ident)
    return [built.hosts["fmi2_host"], "cycles", cycles, steps, f"{folder or built.fmus[ident]}:{cs_model(md)}:{md.guid}"]


def misuse_argv(built: Built, ident: str) -> List:
    """``fmi2_host misuse`` on ``ident``, with the options the default run's test gives it."""
    sys.path.insert(0, str(REPO / "tests" / "anyhost"))
    from anyhost_testkit import misuse_args

    return [built.hosts["fmi2_host"], "misuse", *misuse_args(built.fmus[ident], built.md(ident))]


def assert_misuse_passed(proc, built: Built, ident: str, context: str) -> None:
    """Every case that applies to ``ident`` said "ok", none "FAILED"."""
    from anyhost_testkit import expected_host_cases

    ok = {line[3:] for line in proc.stdout.splitlines() if line.startswith("ok ")}
    assert "FAILED" not in proc.stdout and ok == expected_host_cases(built.md(ident)), context


def me_args(built: Built, ident: str) -> List:
    md = built.md(ident)
    return [built.fmus[ident], md.modelExchange.modelIdentifier, md.guid, len(md.derivatives),
            int(md.numberOfEventIndicators or 0)]


def me_argvs(built: Built, ident: str, tmp: Path) -> Dict[str, List]:
    """The model-exchange host's three modes on ``ident``."""
    host = built.hosts["fmi2_me_host"]
    md = built.md(ident)
    ball = ident == "BouncingBall"
    h, n = (0.01, 200) if ball else (STEP, 2000)
    outs = ",".join(str(v.valueReference) for v in real_vars(md, "output"))
    misuse = [] if ball else ["--nan-input", real_vars(md, "input")[0].valueReference]
    return {
        "replay": [host, "replay", "--substeps", 4, "--events", tmp / f"{ident}_events.csv", *me_args(built, ident),
                   repr(h), n, input_csv(tmp / f"{ident}_in.csv", md, n, h), tmp / f"{ident}_out.csv", outs],
        "cycles": [host, "cycles", 3, n, *me_args(built, ident), repr(h)],
        "misuse": [host, "misuse", *misuse, *me_args(built, ident)],
    }


# --------------------------------------------------------------------------- sanitizers
@pytest.mark.parametrize("mode", ["replay", "cycles"])
@pytest.mark.parametrize("ident", NATIVE_CS)
def test_native_co_simulation_fmus(sanitized, ident, mode, tmp_path):
    argv = replay_argv(sanitized, ident, tmp_path, 2000) if mode == "replay" else cycles_argv(sanitized, ident, 3, 2000)
    assert_clean(*run_child(argv, sanitizer_env(sanitized)))


@pytest.mark.parametrize("mode", ["replay", "cycles"])
@pytest.mark.parametrize("ident", PYTHON)
def test_python_fmus_through_the_pyfmu_layer(sanitized, ident, mode, tmp_path):
    argv = replay_argv(sanitized, ident, tmp_path, 500) if mode == "replay" else cycles_argv(sanitized, ident, 2, 500)
    assert_clean(*run_child(argv, sanitizer_env(sanitized, python=True)))


@pytest.mark.parametrize("ident", NATIVE_CS + (VENDOR,) + PYTHON)
def test_co_simulation_misuse(sanitized, ident):
    """``fmi2_host misuse``: the refusals of the native layer and of the pyfmu layer, sanitized."""
    proc, context = run_child(misuse_argv(sanitized, ident), sanitizer_env(sanitized, python=ident in PYTHON))
    assert_clean(proc, context)
    assert_misuse_passed(proc, sanitized, ident, context)


@pytest.mark.parametrize("mode", ["replay", "cycles", "misuse"])
@pytest.mark.parametrize("ident", [ME, "BouncingBall"])
def test_model_exchange_host(sanitized, ident, mode, tmp_path):
    proc, context = run_child(me_argvs(sanitized, ident, tmp_path)[mode], sanitizer_env(sanitized))
    assert_clean(proc, context)
    if mode == "misuse":
        assert "FAILED" not in proc.stdout and proc.stdout.count("ok ") >= 9, context


@pytest.mark.parametrize("ident", FMI3)
def test_fmi3_fmus(sanitized, ident):
    from fmpy import platform_tuple

    md = sanitized.md(ident)
    out = next(v for v in md.modelVariables if v.name == "leg.length" or v.name == "leg.force")
    argv = [sanitized.hosts["fmi3_host"], sanitized.fmus[ident], platform_tuple, md.coSimulation.modelIdentifier,
            md.guid, repr(STEP), 2000, "", out.valueReference, 6]
    proc, context = run_child(argv, sanitizer_env(sanitized))
    assert_clean(proc, context)
    assert len(proc.stdout.splitlines()) == 2000, context


@pytest.mark.parametrize("mode", ["replay", "cycles"])
def test_an_fmu_out_of_process(sanitized, mode, tmp_path):
    """LADRCNative behind the sanitized shim; each instance's sanitized server in a child."""
    from cosim.fmi.proxy import prepare_out_of_process

    ident = "LADRCNative"
    folder = prepare_out_of_process("controller", sanitized.fmus[ident], ident, tmp_path / "proxied",
                                    binaries=sanitized.proxy)
    argv = (replay_argv(sanitized, ident, tmp_path, 2000, folder) if mode == "replay"
            else cycles_argv(sanitized, ident, 3, 500, folder))
    assert_clean(*run_child(argv, sanitizer_env(sanitized)))


KERNEL_SCRIPT = """
import sys
import cosim
from cosim.master import kernel

with cosim.Simulation(sys.argv[1], ssd_name=sys.argv[2] or None, stop_time=1.0, kernel=True) as sim:
    res = sim.run()
print("rows", len(res), "kernel", kernel._loaded.get("lib") is not None)
"""


def test_the_stepping_kernel_in_a_python_child_with_asan_preloaded(sanitized, tmp_path):
    """The default native system, 1 s, stepped by the sanitized kernel (``kernel=True``: the
    kernel or an error) over the sanitized native FMUs."""
    from cosim.fmi.compile import SANITIZE_VARIABLE, find_compiler

    cc = find_compiler()
    libasan = subprocess.run([*cc.command, "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    if not os.path.isabs(libasan):
        pytest.skip(f"the compiler does not say where libasan.so is ({libasan!r})")
    cache = tmp_path / "cache"
    # the kernel the child compiles is the sanitized one built above (same sources, flags: same cache key)
    (cache / "kernel").mkdir(parents=True)
    shutil.copy2(sanitized.kernel, cache / "kernel" / sanitized.kernel.name)
    env = {**sanitizer_env(sanitized), "ASAN_OPTIONS": ASAN_OPTIONS.replace("detect_leaks=1", "detect_leaks=0"),
           "LD_PRELOAD": libasan, SANITIZE_VARIABLE: SANITIZERS, "STEWART_COSIM_CACHE": str(cache),
           "PATH": os.environ.get("PATH", ""), "PYTHONPATH": os.environ.get("PYTHONPATH", ""),
           "HOME": os.environ.get("HOME", str(tmp_path))}
    path, ssd_name = sanitized.native_system
    proc, context = run_child([sys.executable, "-c", KERNEL_SCRIPT, path, ssd_name or ""], env, cwd=tmp_path)
    assert_clean(proc, context)
    assert "rows 2001 kernel True" in proc.stdout, context


# --------------------------------------------------------------------------- valgrind
VALGRIND = ["valgrind", "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=definite",
            "--show-leak-kinds=definite", "--track-origins=yes"]


def assert_valgrind_clean(proc, context: str) -> None:
    assert proc.returncode == 0, context
    summaries = re.findall(r"ERROR SUMMARY: (\d+) errors", proc.stderr)
    assert summaries and all(s == "0" for s in summaries), context
    assert "definitely lost: 0 bytes" in proc.stderr or "All heap blocks were freed" in proc.stderr, context


@pytest.mark.parametrize("mode", ["replay", "cycles"])
@pytest.mark.parametrize("ident", NATIVE_CS)
def test_valgrind_native_co_simulation_fmus(plain, ident, mode, tmp_path):
    argv = replay_argv(plain, ident, tmp_path, 200) if mode == "replay" else cycles_argv(plain, ident, 2, 200)
    assert_valgrind_clean(*run_child(VALGRIND + argv, {}))


@pytest.mark.parametrize("ident", NATIVE_CS + (VENDOR,))
def test_valgrind_co_simulation_misuse(plain, ident):
    proc, context = run_child(VALGRIND + misuse_argv(plain, ident), {})
    assert_valgrind_clean(proc, context)
    assert_misuse_passed(proc, plain, ident, context)


@pytest.mark.parametrize("mode", ["replay", "cycles", "misuse"])
def test_valgrind_model_exchange_host(plain, mode, tmp_path):
    argv = me_argvs(plain, ME, tmp_path)[mode]
    if mode != "misuse":  # fewer steps: valgrind is slow
        argv = [str(a) for a in argv]
        argv[argv.index("2000")] = "200"
    assert_valgrind_clean(*run_child(VALGRIND + argv, {}))


def test_valgrind_out_of_process_with_the_server(plain, tmp_path):
    """The shim in the host and the server in its child, both under valgrind (``--trace-children``)."""
    from cosim.fmi.proxy import prepare_out_of_process

    ident = "LADRCNative"
    folder = prepare_out_of_process("controller", plain.fmus[ident], ident, tmp_path / "proxied",
                                    binaries=plain.proxy)
    proc, context = run_child(VALGRIND + ["--trace-children=yes"] + replay_argv(plain, ident, tmp_path, 200, folder),
                              {})
    assert_valgrind_clean(proc, context)
    assert len(re.findall(r"ERROR SUMMARY", proc.stderr)) >= 2, "the server did not run under valgrind" + context
