"""Our Python FMUs in a Python host of another environment: fmpy in a venv that lacks scipy.

The FMU runs in the host's interpreter. Before it imports its slave it checks that the
packages of ``resources/requirements.txt`` import (``resources/pyfmu_env.py``): where
some are missing and the host runs the build's Python version, it takes them from the
build's site-packages (``python.site`` in ``resources/pyfmu.cfg``); otherwise
``fmi2Instantiate`` fails with a message that names what is missing and the ways out.

The second environment is a venv without pip whose only packages are fmpy and what
fmpy needs, taken from this environment by a ``.pth`` file: no scipy, no threadpoolctl.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import textwrap
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.fmu

#: what fmpy imports to load and simulate an FMU (and nothing of the FMUs' own needs)
FMPY_PACKAGES = ("fmpy", "numpy", "numpy.libs", "attr", "attrs", "lxml", "msgpack")

RUN = textwrap.dedent("""
    import sys
    import fmpy
    try:
        import scipy
        print("scipy importable")
    except ImportError:
        pass
    try:
        r = fmpy.simulate_fmu(sys.argv[1], stop_time=0.01)
        print("rows", len(r))
    except Exception as e:
        print("failed:", e)
""")


@pytest.fixture(scope="module")
def bare_python(tmp_path_factory):
    """A venv with fmpy and its dependencies only (no scipy, no threadpoolctl)."""
    root = tmp_path_factory.mktemp("bare_venv")
    venv, shelf = root / "venv", root / "shelf"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    shelf.mkdir()
    here = Path(sysconfig.get_paths()["purelib"])
    for name in FMPY_PACKAGES:
        src = here / name
        if src.exists():
            (shelf / name).symlink_to(src)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "shelf.pth").write_text(str(shelf) + "\n")
    return py


def _run(py, fmu):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "STEWART_COSIM"))}
    out = subprocess.run([str(py), "-c", RUN, str(fmu)], capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_the_bare_venv_lacks_scipy(bare_python):
    """The control: the host environment really is without scipy (and runs fmpy)."""
    out = subprocess.run([str(bare_python), "-c", "import fmpy, numpy\nimport scipy"], capture_output=True,
                         text=True)
    assert "No module named 'scipy'" in out.stderr


@pytest.mark.parametrize("name", ["StewartPlatform", "LADRC"])
def test_a_host_of_the_same_python_takes_what_it_lacks_from_the_build(bare_python, build, name):
    out = _run(bare_python, build(name))
    assert "rows 21" in out, out  # 0.01 s at fmpy's output interval of 0.5 ms, t = 0 included
    assert "scipy importable" not in out  # the host itself still lacks it: the FMU found the build's


def _copy(fmu, out, edit):
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            data = edit(item.filename, zin.read(item.filename))
            if data is not None:
                zout.writestr(item, data)
    return out


def test_without_the_environment_check_the_same_host_fails_as_before(bare_python, build, tmp_path):
    """The control: the FMU without ``resources/pyfmu_env.py`` (as built before) cannot run there."""
    fmu = _copy(build("StewartPlatform"), tmp_path / "StewartPlatform.fmu",
                lambda name, data: None if name == "resources/pyfmu_env.py" else data)
    out = _run(bare_python, fmu)
    assert "rows" not in out and "failed:" in out and "No module named 'scipy'" in out, out


def test_a_host_of_another_python_gets_a_message_that_names_what_is_missing(bare_python, build, tmp_path):
    version = f"python.version = {sys.version_info[0]}.{sys.version_info[1]}".encode()
    fmu = _copy(build("StewartPlatform"), tmp_path / "StewartPlatform.fmu",  # as if built with another Python
                lambda name, data: data.replace(version, b"python.version = 3.99")
                if name == "resources/pyfmu.cfg" else data)
    out = _run(bare_python, fmu)
    assert "rows" not in out and "failed:" in out, out
    # the FMU's log line (fmpy's logger prints it) says what is missing, why, and what to do
    assert "fmi2Instantiate: cannot create the Python slave" in out
    assert "needs scipy, threadpoolctl, which the host's Python" in out
    assert "built with Python 3.99" in out and "-m pip install -r" in out and "StewartPlatformNative.fmu" in out


def test_the_message_names_missing_packages_and_the_ways_out(tmp_path, monkeypatch):
    """``pyfmu_env.prepare`` on its own: another Python version, a package that does not exist."""
    src = Path(__file__).resolve().parents[2] / "fmus" / "pyfmu" / "env.py"
    shutil.copy(src, tmp_path / "pyfmu_env.py")
    (tmp_path / "requirements.txt").write_text("numpy>=1.24\nno-such-package-xyz>=1\n")
    (tmp_path / "pyfmu.cfg").write_text("python.version = 3.99\npython.site = /nowhere\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    env = importlib.import_module("pyfmu_env")
    with pytest.raises(ImportError) as e:
        env.prepare(str(tmp_path))
    msg = str(e.value)
    assert "needs no-such-package-xyz" in msg and "numpy" not in msg.split("needs")[1].split(",")[0]
    assert "built with Python 3.99" in msg and f"this is Python {sys.version_info[0]}.{sys.version_info[1]}" in msg
    assert "-m pip install -r" in msg and "native twin" in msg
    # the same version with a site folder that lacks it too: the message says so
    (tmp_path / "pyfmu.cfg").write_text(f"python.version = {sys.version_info[0]}.{sys.version_info[1]}\n"
                                        f"python.site = {tmp_path}\n")
    with pytest.raises(ImportError, match="the build's packages .* do not have them either"):
        env.prepare(str(tmp_path))
    (tmp_path / "requirements.txt").write_text("numpy>=1.24\n")
    env.prepare(str(tmp_path))  # everything importable: nothing to do
