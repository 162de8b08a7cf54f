"""Shared fixtures: the calibrated platform, and FMUs built once per test session."""
from __future__ import annotations

from typing import Dict, NamedTuple

import numpy as np
import pytest

from stewart_model import Dynamics, Platform


@pytest.fixture(scope="session")
def platform() -> Platform:
    return Platform.from_calibration()


@pytest.fixture(scope="session")
def dyn(platform) -> Dynamics:
    return Dynamics(platform)


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """A session folder the project's FMUs are built into (each at most once)."""
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def build(fmu_dir):
    """``build(name)`` returns the path of that FMU, built once per test session."""
    from stewart_cosim.build import build_fmu

    def _build(name):
        return build_fmu(name, fmu_dir)

    return _build


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)


@pytest.fixture(scope="session")
def default_ssp(tmp_path_factory):
    """The default system packed with freshly built FMUs, once per session."""
    from stewart_cosim.system import default_ssp as pack

    return pack(tmp_path_factory.mktemp("system"))


# ---------------------------------------------------------------------- BLAS kernels
#: OpenBLAS core types a test may ask for, each with the CPU flag it needs
#: (``/proc/cpuinfo``); forcing a kernel the CPU cannot run would crash the child.
_CORE_TYPES = (("SkylakeX", "avx512f"), ("Haswell", "avx2"), ("Sandybridge", "avx"), ("Prescott", "sse3"))

_KERNEL_SCRIPT = ("import json, numpy, threadpoolctl; print(json.dumps(sorted("
                  "i.get('architecture') or '?' for i in threadpoolctl.threadpool_info() "
                  "if i.get('internal_api') == 'openblas')))")


def _blas_environment(overlay):
    """This process's environment with the OpenBLAS variables replaced by ``overlay``."""
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith("OPENBLAS_")}
    env.update(overlay)
    return env


class BlasKernel(NamedTuple):
    """One OpenBLAS kernel choice: a label, the variables that force it, and a whole environment with them."""

    label: str
    overlay: Dict[str, str]
    env: Dict[str, str]


@pytest.fixture(scope="session")
def blas_kernels():
    """``[BlasKernel]``: environments under which numpy picks different OpenBLAS kernels.

    The first is the environment without any ``OPENBLAS_*`` variable (the kernel
    OpenBLAS picks for this CPU); each other one sets ``OPENBLAS_CORETYPE`` to a
    kernel this CPU can run and that a child process really picks (asked of
    threadpoolctl there), different from all before it; at most three in all. A
    test that compares results across them is only a test if the kernels differ, so
    this skips where fewer than two differ (numpy without OpenBLAS, a CPU with one
    kernel).
    """
    import json
    import subprocess
    import sys

    try:
        with open("/proc/cpuinfo") as f:
            flags = set(next((line for line in f if line.startswith("flags")), "").split())
    except OSError:
        flags = set()

    def kernel(overlay):
        proc = subprocess.run([sys.executable, "-c", _KERNEL_SCRIPT], env=_blas_environment(overlay),
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, f"asking threadpoolctl under {overlay}: {proc.stderr}"
        return tuple(json.loads(proc.stdout))

    default = kernel({})
    if not default:
        pytest.skip("numpy does not use OpenBLAS here: no kernels to choose between")
    out, seen = [BlasKernel(f"default ({'/'.join(default)})", {}, _blas_environment({}))], {default}
    for core, flag in _CORE_TYPES:
        if flag in flags and len(out) < 3:
            overlay = {"OPENBLAS_CORETYPE": core}
            picked = kernel(overlay)
            if picked not in seen:
                seen.add(picked)
                out.append(BlasKernel(f"{core} ({'/'.join(picked)})", overlay, _blas_environment(overlay)))
    if len(out) < 2:
        pytest.skip(f"this CPU offers one OpenBLAS kernel only ({default}); nothing to compare")
    return out


# ---------------------------------------------------------------------- a locale with a decimal comma
_COMMA_LOCALES = ("de_DE.UTF-8", "de_DE.utf8", "fr_FR.UTF-8", "fr_FR.utf8", "de_DE", "fr_FR")


@pytest.fixture(scope="session")
def decimal_comma_locale(tmp_path_factory):
    """The name of a locale whose decimal point is a comma, usable with ``setlocale``.

    An installed one if there is one; else ``de_DE.UTF-8`` compiled here with glibc's
    ``localedef`` from the system's locale sources (Debian's ``locales`` package) into a
    session folder, with ``LOCPATH`` pointing there for the session. Skips, saying what
    to install, where neither is possible.
    """
    import locale
    import os
    import shutil
    import subprocess

    old = locale.setlocale(locale.LC_NUMERIC)
    try:
        for name in _COMMA_LOCALES:
            try:
                locale.setlocale(locale.LC_NUMERIC, name)
            except locale.Error:
                continue
            if locale.localeconv()["decimal_point"] == ",":
                yield name
                return
    finally:
        locale.setlocale(locale.LC_NUMERIC, old)
    localedef = shutil.which("localedef")
    if localedef is None or not os.path.isfile("/usr/share/i18n/locales/de_DE"):
        pytest.skip("no locale with a decimal comma is installed and none can be compiled "
                    "(install Debian's 'locales' package, or generate de_DE.UTF-8)")
    folder = tmp_path_factory.mktemp("locales")
    proc = subprocess.run([localedef, "-i", "de_DE", "-f", "UTF-8", str(folder / "de_DE.UTF-8")],
                          capture_output=True, text=True, timeout=120)
    if not (folder / "de_DE.UTF-8").is_dir():
        pytest.skip(f"localedef could not compile de_DE.UTF-8: {proc.stderr.strip()[-500:]}")
    saved = os.environ.get("LOCPATH")
    os.environ["LOCPATH"] = str(folder)
    try:
        yield "de_DE.UTF-8"
    finally:
        if saved is None:
            os.environ.pop("LOCPATH", None)
        else:
            os.environ["LOCPATH"] = saved
