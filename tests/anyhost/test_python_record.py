"""How an FMU finds its Python in a host without one: the build's record, STEWART_COSIM_PYTHON,
``stewart-cosim target-env``, and what happens without a libpython or a compiler.

The C host (``tests/hosts/fmi2_host.c``, mode ``time``) runs each case in an empty
environment, plus at most the one documented variable.
"""
from __future__ import annotations

import logging
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import stewart_cosim.build as B

pytestmark = pytest.mark.fmu


def _cfg(folder: Path) -> dict:
    out = {}
    for line in (folder / "resources" / "pyfmu.cfg").read_text().splitlines():
        key, sep, value = line.partition("=")
        if sep and not line.lstrip().startswith("#"):
            out[key.strip()] = value.strip()
    return out


def _with_record(fmu, tmp_path: Path, **record) -> Path:
    """A copy of an extracted FMU whose pyfmu.cfg has ``record`` in place of its python.* lines."""
    folder = tmp_path / fmu.model_identifier
    shutil.copytree(fmu.directory, folder)
    cfg = folder / "resources" / "pyfmu.cfg"
    lines = [ln for ln in cfg.read_text().splitlines() if not ln.startswith("python.")]
    lines += [f"{k.replace('_', '.', 1)} = {v}" for k, v in record.items()]
    cfg.write_text("\n".join(lines) + "\n")
    return folder


@pytest.fixture(scope="module")
def host_with_env(c_host, tmp_path_factory):
    """``run(env, *args)``: the C host with exactly the environment ``env``."""
    from anyhost_testkit import HostRun

    cwd = tmp_path_factory.mktemp("record_cwd")

    def run(env, *args, timeout=300.0):
        argv = (str(c_host),) + tuple(str(a) for a in args)
        proc = subprocess.run(argv, env=dict(env), cwd=cwd, capture_output=True, text=True, timeout=timeout)
        return HostRun(argv, proc.returncode, proc.stdout, proc.stderr, dict(env))

    return run


def _args(folder: Path, fmu, steps: int = 20):
    return ("time", folder, fmu.model_identifier, fmu.guid, "0.0005", steps)


@pytest.mark.parametrize("component", ["plant", "controller", "excitation"])
def test_the_record_names_the_building_interpreter(host_fmus, component):
    cfg = _cfg(host_fmus[component].directory)
    expected = B.python_record()
    assert {k: cfg[k] for k in expected} == expected
    assert Path(cfg["python.libpython"]).is_file() and cfg["python.version"] == "%d.%d" % sys.version_info[:2]
    assert cfg["guid"] == host_fmus[component].guid and cfg["class"] == host_fmus[component].model_identifier


def test_without_a_libpython_the_message_says_what_to_set(host_fmus, host_with_env, tmp_path):
    fmu = host_fmus["controller"]
    folder = _with_record(fmu, tmp_path, python_executable="/nowhere/bin/python", python_libpython="",
                          python_version="3.11")
    run = host_with_env({}, *_args(folder, fmu))
    assert run.returncode != 0, run.describe()
    assert "names no shared libpython" in run.stderr and "STEWART_COSIM_PYTHON" in run.stderr, run.describe()


def test_a_libpython_that_is_gone_is_named(host_fmus, host_with_env, tmp_path):
    fmu = host_fmus["controller"]
    folder = _with_record(fmu, tmp_path, python_executable="/nowhere/bin/python",
                          python_libpython="/nowhere/lib/libpython3.11.so.1.0", python_version="3.11")
    run = host_with_env({}, *_args(folder, fmu))
    assert run.returncode != 0, run.describe()
    assert "cannot load libpython /nowhere/lib/libpython3.11.so.1.0" in run.stderr, run.describe()


def test_STEWART_COSIM_PYTHON_overrides_the_record(host_fmus, host_with_env, tmp_path):
    """A record that cannot work, and the one variable naming a Python: the FMU runs."""
    fmu = host_fmus["controller"]
    folder = _with_record(fmu, tmp_path, python_executable="/nowhere/bin/python", python_libpython="",
                          python_version="3.11")
    run = host_with_env({"STEWART_COSIM_PYTHON": sys.executable}, *_args(folder, fmu))
    assert run.returncode == 0 and "us_per_doStep=" in run.stdout, run.describe()


def test_a_wrong_STEWART_COSIM_PYTHON_is_named(host_fmus, host_with_env):
    fmu = host_fmus["controller"]
    run = host_with_env({"STEWART_COSIM_PYTHON": "/nowhere/bin/python3"}, *_args(fmu.directory, fmu))
    assert run.returncode != 0, run.describe()
    assert "STEWART_COSIM_PYTHON=/nowhere/bin/python3 could not describe itself" in run.stderr, run.describe()


def test_target_env_prepares_a_python_and_retargets_the_fmu(default_ssp, host_with_env, tmp_path):
    """``stewart-cosim target-env DIR --fmu F``: a venv with numpy and scipy only, and the FMU's
    record pointing at it; the FMU then runs from a bare C process with that Python."""
    from fmpy import read_model_description

    fmu = tmp_path / "LADRC.fmu"
    shutil.copy(Path(default_ssp).parent / "fmus" / "LADRC.fmu", fmu)
    exe = shutil.which("stewart-cosim", path=str(Path(sys.executable).parent))
    target = tmp_path / "fmu-python"
    done = subprocess.run([exe, "target-env", str(target), "--fmu", str(fmu)], capture_output=True, text=True,
                          timeout=900)
    assert done.returncode == 0, done.stderr
    assert f"export STEWART_COSIM_PYTHON={target / 'bin' / 'python'}" in done.stdout
    folder = tmp_path / "LADRC"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    assert _cfg(folder)["python.executable"] == str(target / "bin" / "python")
    # only the run-time packages (and pip) are in the new environment, not stewart-cosim or fmpy
    listed = subprocess.run([str(target / "bin" / "python"), "-m", "pip", "list", "--format=freeze"],
                            capture_output=True, text=True).stdout.lower()
    assert "numpy==" in listed and "scipy==" in listed and "fmpy" not in listed and "stewart" not in listed
    md = read_model_description(str(folder / "modelDescription.xml"), validate=False)
    run = host_with_env({}, "time", folder, "LADRC", md.guid, "0.0005", 20)
    assert run.returncode == 0 and "us_per_doStep=" in run.stdout, run.describe()


def test_without_a_compiler_the_build_keeps_pythonfmus_binary_and_says_so(tmp_path, monkeypatch, caplog):
    """No C compiler: a warning naming what is lost, an FMU that still validates (pythonfmu's
    binary, Python hosts only) and a model description that says which binary it has."""
    from cosim.fmi import compile as native

    def no_compiler(*a, **k):
        raise native.CompilerNotFound("no C compiler found (tried cc, gcc, clang on PATH); install one")

    monkeypatch.setattr(native, "compile_shared", no_compiler)
    with caplog.at_level(logging.WARNING, logger="stewart_cosim.build"):
        fmu = B.build_fmu("BaseExcitation", tmp_path, force=True)
    assert "keeps pythonfmu's binary, which runs in Python hosts only" in caplog.text
    assert "no C compiler found" in caplog.text
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
        md = z.read("modelDescription.xml").decode()
    assert "binaries/linux64/BaseExcitation.so" in names and "resources/pyfmu.cfg" not in names
    assert "Python hosts only, no C compiler at build time" in md
    with pytest.raises(B.BuildError, match="no C compiler found"):
        B.attach_pyfmu(fmu, strict=True)
