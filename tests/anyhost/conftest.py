"""Fixtures for the any-host tests: our FMUs driven by a plain C host in a bare process.

``tests/hosts/fmi2_host.c`` is a generic FMI 2.0 co-simulation host in C (libc,
libdl, libm; see its header comment). These fixtures

- compile it once per session with ``cc`` from ``PATH``
  (``-O2 -std=c99 -Wall -Wextra -Werror``, fmpy's FMI 2.0 headers; :func:`c_host`),
- run it as a child process with an empty environment (not even ``PATH``: the
  binary is called by its absolute path; :func:`run_host`). That is what "loads in
  any host" means: nothing of this Python process (``PYTHONHOME``, ``PYTHONPATH``,
  an interpreter already in memory) may be needed;
- extract the three FMUs of the default system (``tests/conftest.py``'s
  ``default_ssp``: built once per session and packed with the SSP) with zipfile into
  folders, and read what the host is told on its command line: model identifier,
  GUID, value references (:func:`host_fmus`);
- run the default system closed loop in our master once (:func:`closed_loop`), which
  gives every FMU realistic inputs to replay, and resolve the values the master sets
  on each component before initialization (:func:`system_parameters`), so that a
  replay sets the same.

``tests/hosts/fmi2_me_host.c``, the model-exchange host, is compiled and run the same way
(:func:`me_host`, :func:`run_me_host`; ``test_me_host.py``).

Helpers are in :mod:`anyhost_testkit`.

Development aid, off by default: with ``STEWART_ANYHOST_PRELOAD=/path/to/libpython3.X.so``
in pytest's environment, the children get ``LD_PRELOAD`` (that library),
``PYTHONHOME`` and ``PYTHONPATH`` (this interpreter's). That lets pythonfmu 0.7.0's
binary (which needs an interpreter already in the process) run in the host; a child
that aborts at exit still fails its test. A warning (and, when pytest is given this
folder, the session header) says when it is on.
"""
from __future__ import annotations

import shutil
import subprocess
import warnings
import zipfile
from pathlib import Path
from typing import Dict, List

import pytest

from anyhost_testkit import (COMPONENTS, HOST_SOURCE, LOOP_STEPS, ME_HOST_SOURCE, PARAMETER_SET, PRELOAD_VARIABLE,
                             STEP, ClosedLoop, HostFMU, HostRun, Parameter, child_env, compile_host, libm_env)


def pytest_report_header(config):
    env = child_env()
    if env:
        return (f"anyhost: {PRELOAD_VARIABLE} is set: the C host runs with {sorted(env)} in its environment "
                "(a development aid; the tests are meant for an empty environment)")
    return None


@pytest.fixture(scope="session")
def c_host(tmp_path_factory) -> Path:
    """The C host, compiled from ``tests/hosts/fmi2_host.c`` for this session."""
    cc = shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler ('cc') on PATH: the any-host tests compile tests/hosts/fmi2_host.c")
    import fmpy

    include = Path(fmpy.__file__).parent / "c-code"
    assert (include / "fmi2FunctionTypes.h").is_file(), f"fmpy ships no FMI 2.0 headers in {include}"
    exe = tmp_path_factory.mktemp("c_host") / "fmi2_host"
    cmd = [cc, "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{include}", str(HOST_SOURCE),
           "-o", str(exe), "-ldl", "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, f"compiling the C host failed:\n{' '.join(cmd)}\n{proc.stdout}{proc.stderr}"
    return exe


@pytest.fixture(scope="session")
def me_host(tmp_path_factory) -> Path:
    """The model-exchange host, compiled from ``tests/hosts/fmi2_me_host.c`` for this session
    (``-ffp-contract=off`` as the master's kernel and the FMUs: its integrator's sums as written)."""
    from cosim.fmi.compile import FP_FLAGS

    try:
        return compile_host(ME_HOST_SOURCE, tmp_path_factory.mktemp("me_host") / "fmi2_me_host", FP_FLAGS)
    except FileNotFoundError as e:
        pytest.skip(f"{e}: the model-exchange host tests compile tests/hosts/fmi2_me_host.c")


@pytest.fixture(scope="session")
def run_me_host(me_host, tmp_path_factory):
    """``run_me_host(*args, timeout=...) -> HostRun``: the model-exchange host with an empty environment."""
    cwd = tmp_path_factory.mktemp("me_host_cwd")

    def run(*args, timeout: float = 600.0) -> HostRun:
        argv = (str(me_host),) + tuple(str(a) for a in args)
        env = libm_env()
        proc = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)
        return HostRun(argv, proc.returncode, proc.stdout, proc.stderr, env)

    return run


@pytest.fixture(scope="session")
def run_host(c_host, tmp_path_factory):
    """``run_host(*args, timeout=...) -> HostRun``: the C host as a child with an empty environment."""
    env = child_env()
    if env:
        warnings.warn(f"{PRELOAD_VARIABLE} is set: the C host runs with {sorted(env)} in its environment, "
                      "not an empty one (a development aid)")
    cwd = tmp_path_factory.mktemp("c_host_cwd")

    def run(*args, timeout: float = 600.0, extra_env=None) -> HostRun:
        """``extra_env``: variables added to the (empty) environment, e.g. ``OPENBLAS_CORETYPE``."""
        argv = (str(c_host),) + tuple(str(a) for a in args)
        run_env = {**env, **libm_env(), **(extra_env or {})}
        proc = subprocess.run(argv, env=run_env, cwd=cwd, capture_output=True, text=True, timeout=timeout)
        return HostRun(argv, proc.returncode, proc.stdout, proc.stderr, run_env)

    return run


@pytest.fixture(scope="session")
def host_fmus(default_ssp, tmp_path_factory) -> Dict[str, HostFMU]:
    """``{component: HostFMU}``: the session's three FMUs, each extracted with zipfile into a folder."""
    from fmpy import read_model_description

    fmus_dir = Path(default_ssp).parent / "fmus"
    root = tmp_path_factory.mktemp("anyhost_fmus")
    out = {}
    for component, ident in COMPONENTS.items():
        fmu = fmus_dir / f"{ident}.fmu"
        assert fmu.is_file(), f"the session build has no {fmu}"
        folder = root / ident
        with zipfile.ZipFile(fmu) as z:
            z.extractall(folder)
        md = read_model_description(str(folder / "modelDescription.xml"), validate=False)
        assert md.coSimulation is not None and md.coSimulation.modelIdentifier == ident
        assert (folder / "binaries" / "linux64" / f"{ident}.so").is_file(), f"{fmu} has no linux64 binary"
        out[component] = HostFMU(component, folder, ident, md.guid, {v.name: v for v in md.modelVariables})
    return out


@pytest.fixture(scope="session")
def closed_loop(default_ssp) -> ClosedLoop:
    """The default system with ``ladrc_500_500``, 1 s, Gauss-Seidel, in our master; every output recorded."""
    import cosim

    sim = cosim.Simulation(default_ssp, step_size=STEP, scheme="gauss-seidel", stop_time=LOOP_STEPS * STEP,
                           parameter_set=PARAMETER_SET)
    try:
        result = sim.run()
        order = list(sim.order)
        links = []
        for link in sim.links:
            assert link.source.component is not None and link.target.component is not None, link
            assert (link.factor, link.offset) == (1.0, 0.0), f"{link}: a replay passes values unchanged"
            links.append((link.source.component, link.source.name, link.target.component, link.target.name))
    finally:
        sim.close()
    assert len(result) == LOOP_STEPS + 1
    return ClosedLoop(result, order, links, LOOP_STEPS)


@pytest.fixture(scope="session")
def system_parameters(default_ssp, host_fmus) -> Dict[str, List[Parameter]]:
    """``{component: [(type, vr, value), ...]}``: what the master sets before initialization.

    The values :func:`stewart_cosim.inspection.parameter_table` resolves for ``ladrc_500_500``
    (the SSD's bindings, then the set) that are not the FMU's own start values:
    parameters, and unconnected inputs bound to a value (the plant's
    ``payload.wrench``, the controller's ``reference``).
    """
    from stewart_cosim.inspection import PARAMETER_CAUSALITIES, parameter_table

    table = parameter_table(default_ssp, parameter_set=PARAMETER_SET,
                            causalities=tuple(PARAMETER_CAUSALITIES) + ("input",))
    out = {}
    for component, entries in table["components"].items():
        fmu = host_fmus[component]
        out[component] = [(e["type"], fmu.vr(name), e["value"]) for name, e in entries.items()
                          if e["origin"] != "fmu"]
    return out


@pytest.fixture(scope="session")
def fmpy_reference(host_fmus, system_parameters, closed_loop):
    """``fmpy_reference(component) -> (input names, inputs (N, n), outputs (N, m))``, computed once each.

    The component's recorded closed-loop inputs replayed under fmpy with the
    master's parameters (:func:`anyhost_testkit.fmpy_replay`); outputs are every
    Real output in value-reference order.
    """
    from anyhost_testkit import fmpy_replay

    cache = {}

    def get(component: str):
        if component not in cache:
            fmu = host_fmus[component]
            names, values = closed_loop.inputs_of(component)
            cache[component] = (names, values, fmpy_replay(fmu, system_parameters[component], names, values,
                                                           fmu.outputs))
        return cache[component]

    return get
