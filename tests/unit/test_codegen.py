"""The generated C of the nonlinear plant against the numpy reference.

``stewart_model.codegen`` traces the numpy model with CasADi and writes C;
``fmus/native/plant_core.c`` integrates a communication step with it. Both are
compiled here (once per module) and loaded with ctypes; every function must give
the numpy model's numbers (``Dynamics.derivative``, ``Dynamics.outputs``, the home
mass matrix and ``H_p``, ``rk4_step`` + ``Dynamics.outputs`` over many steps) at
random states, inputs and physically valid random platforms.

Agreement is measured per 3-vector of one unit (a velocity, an angular acceleration,
three leg lengths): the largest difference over the largest magnitude of the
reference's 3-vector (over the whole run, for trajectories).
"""
from __future__ import annotations

import shutil
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest

from stewart_cosim.build import compile_plant_core
from stewart_model import BaseMotion, Dynamics, Platform
from stewart_model.integrate import rk4_step
from stewart_model.kinematics import inverse_kinematics
from stewart_model.rotations import omega_matrix, rotation

pytest.importorskip("casadi", reason="generating the plant's C needs CasADi (pip install casadi)")

from stewart_model import codegen  # noqa: E402
from stewart_model.codegen import N_PARAMS, PlantCore, PlantCoreError, params_vector  # noqa: E402

H = 5e-4
REL_FUNCTIONS = 1e-13  # one evaluation
REL_STEPS = 1e-12  # 200 communication steps

ROOT = Path(__file__).resolve().parents[2]
#: the plant FMU's inputs in the order of plant_core.h's u[42]
INPUT_ORDER = ([f"leg.force[{i}]" for i in range(1, 7)] + [f"payload.wrench[{i}]" for i in range(1, 7)]
               + [f"base.{q}[{i}]" for q in ("pose", "velocity", "acceleration", "jerk", "snap") for i in range(1, 7)])


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def core_path(tmp_path_factory):
    from cosim.fmi.compile import CompilerNotFound

    try:
        return compile_plant_core(tmp_path_factory.mktemp("plant_core"))
    except CompilerNotFound as e:
        pytest.skip(f"no C compiler to build the generated plant core: {e}")


@pytest.fixture(scope="module")
def core(core_path):
    return PlantCore(core_path)


def perturbed_platform(seed: int, gravity: bool) -> Platform:
    """The calibrated platform with every parameter perturbed (a valid platform).

    Masses, inertias, stiffness and damping scaled by 0.5 to 2 (per leg where the
    parameter is per leg), joints moved by ~2 mm, the payload's centre of mass by
    ~1 cm, its inertia rotated (off-diagonal terms), free lengths preloaded by up to
    1 mm, and gravity of 9.81 m/s2 in a random direction or none. Seed 0: the
    calibrated platform (with gravity -9.81 m/s2 along z if asked).
    """
    if seed == 0:  # as shipped, on the ground if asked
        pl = Platform.from_calibration()
        return Platform.from_dict({**pl.to_dict(), "gravity": [0.0, 0.0, -9.81]}) if gravity else pl
    rng = np.random.default_rng(seed)
    d = Platform.from_calibration().to_dict()
    g, pl, lg = d["geometry"], d["payload"], d["leg"]

    def scale(x, size=None):
        return (np.asarray(x) * rng.uniform(0.5, 2.0, size)).tolist()

    g["base_joint"] = (np.array(g["base_joint"]) + rng.normal(0, 2e-3, (6, 3))).tolist()
    g["payload_joint"] = (np.array(g["payload_joint"]) + rng.normal(0, 2e-3, (6, 3))).tolist()
    g["home_position"] = (np.array(g["home_position"]) + rng.normal(0, 1e-3, 3)).tolist()
    pl["mass"] = scale(pl["mass"])
    pl["com"] = (np.array(pl["com"]) + rng.normal(0, 1e-2, 3)).tolist()
    R = rotation(rng.normal(0, 0.3, 3))
    I = np.diag(pl["inertia"]) * rng.uniform(0.8, 1.25, 3)
    I[2] = min(I[2], 0.98 * (I[0] + I[1]))  # principal moments keep the triangle inequality
    I = R @ np.diag(I) @ R.T * rng.uniform(0.5, 2.0)
    pl["inertia"] = (0.5 * (I + I.T)).tolist()
    lg["stiffness"] = scale(lg["stiffness"], 6)
    lg["damping"] = scale(lg["damping"], 6)
    home = Platform.from_dict(d).geometry.home_lengths()  # with the moved joints
    lg["free_length"] = (home + rng.uniform(-1e-3, 1e-3, 6)).tolist()
    for part in ("upper", "lower"):
        lg[part]["mass"] = scale(lg[part]["mass"])
        lg[part]["com_distance"] = lg[part]["com_distance"] * rng.uniform(0.8, 1.2)
        lg[part]["inertia_axial"] = scale(lg[part]["inertia_axial"])
        lg[part]["inertia_transverse"] = scale(lg[part]["inertia_transverse"])
    if gravity:
        n = rng.normal(size=3)
        d["gravity"] = (9.81 * n / np.linalg.norm(n)).tolist()
    return Platform.from_dict(d)


#: (id, seed, gravity): seed 0 is the calibrated platform as shipped
PLATFORMS = [("calibrated", 0, False), ("calibrated-gravity", 0, True), ("perturbed1", 1, False),
             ("perturbed2-gravity", 2, True), ("perturbed3-gravity", 3, True), ("perturbed4", 4, False)]


@pytest.fixture(params=PLATFORMS, ids=[p[0] for p in PLATFORMS])
def platform_case(request):
    name, seed, gravity = request.param
    return name, perturbed_platform(seed, gravity)


def random_inputs(rng, k: int):
    """A state within a few mm / mrad of home, base motion, leg forces, wrench."""
    X = np.concatenate([rng.uniform(-5e-3, 5e-3, 3), rng.uniform(-0.05, 0.05, 3), rng.normal(0, 0.05, 3),
                        rng.normal(0, 0.5, 3)])
    base = BaseMotion(np.concatenate([rng.uniform(-3e-3, 3e-3, 3), rng.uniform(-0.03, 0.03, 3)]),
                      rng.normal(0, 0.02, 6), rng.normal(0, 2.0, 6))
    if k % 4 == 0:  # a base at rest now and then
        base = BaseMotion.at_rest()
    return X, base, rng.normal(0, 20.0, 6), rng.normal(0, 5.0, 6)


def block_rel(a, ref):
    """Largest difference over the largest reference magnitude, per 3-vector (last axis
    in threes; earlier axes, e.g. time, pooled)."""
    a = np.asarray(a).reshape(-1, np.shape(a)[-1] // 3, 3)
    ref = np.asarray(ref).reshape(a.shape)
    diff = np.abs(a - ref).max(axis=(0, 2))
    scale = np.abs(ref).max(axis=(0, 2))
    return np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0), diff)


# ---------------------------------------------------------------------- generation
def test_parameter_vector_is_the_fmu_parameter_table():
    from stewart_model.parameter_table import PLATFORM_PARAMETERS, scalar_names, scalars

    assert N_PARAMS == 81 == len(scalar_names(PLATFORM_PARAMETERS))
    pl = Platform.from_calibration()
    np.testing.assert_array_equal(params_vector(pl), [v for _, v, _ in scalars(pl)])


def test_generate_writes_self_contained_c(tmp_path):
    g = codegen.generate(tmp_path)
    text = g.source.read_text()
    assert "casadi.h" not in text and "#include <math.h>" in text  # no CasADi runtime
    for name in codegen.FUNCTION_NAMES:
        assert f"int {name}(const casadi_real** arg" in g.header.read_text()
    assert f"#define STEWART_GEN_N_PARAMS {N_PARAMS}" in g.layout.read_text()
    before = {p: p.stat().st_mtime_ns for p in g.paths}
    codegen.generate(tmp_path)  # unchanged model: files untouched
    assert {p: p.stat().st_mtime_ns for p in g.paths} == before


def test_library_refuses_another_parameter_table(core_path, monkeypatch):
    monkeypatch.setattr(codegen, "param_names", lambda: "payload.mass;" + ";".join(["x"] * 80))
    with pytest.raises(PlantCoreError, match="another parameter table"):
        PlantCore(core_path)


def test_no_library_is_a_clear_error(tmp_path):
    with pytest.raises(PlantCoreError, match="cannot load"):
        PlantCore(tmp_path / "missing.so")


# ---------------------------------------------------------------------- functions
def test_derivative_and_outputs_match_numpy(core, platform_case):
    name, pl = platform_case
    dyn, p = Dynamics(pl), params_vector(pl)
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    worst_d = np.zeros(4)
    worst_y = np.zeros(10)
    for k in range(25):
        X, base, Fa, wrench = random_inputs(rng, k)
        worst_d = np.maximum(worst_d, block_rel(core.derivative(X, base, Fa, wrench, p),
                                                dyn.derivative(X, base, Fa, wrench)))
        worst_y = np.maximum(worst_y, block_rel(core.outputs(X, base, Fa, wrench, p),
                                                dyn.outputs(X, base, Fa, wrench)))
    assert worst_d.max() < REL_FUNCTIONS, f"derivative: relative difference per 3-vector {worst_d}"
    assert worst_y.max() < REL_FUNCTIONS, f"outputs: relative difference per 3-vector {worst_y}"


def test_home_mass_matrix_and_hp_match_numpy(core, platform_case):
    _, pl = platform_case
    M, Hp = core.home_mass_hp(params_vector(pl))
    M_ref = Dynamics(pl).mass_matrix(np.zeros(6))
    Hp_ref = inverse_kinematics(pl.geometry, np.zeros(6)).Hp
    assert np.abs(M - M_ref).max() <= REL_FUNCTIONS * np.abs(M_ref).max()
    assert np.abs(Hp - Hp_ref).max() <= REL_FUNCTIONS * np.abs(Hp_ref).max()


@pytest.mark.parametrize("scales", [(1.0, 1.0), (0.2, 0.2), (5.0, 5.0), (2.0, 0.5)],
                         ids=lambda s: f"mass{s[0]}-inertia{s[1]}")
def test_home_functions_give_the_controller_decoupling(core, scales):
    """The caller scales the payload's mass and inertia in params, as the controller does."""
    from stewart_ladrc.decoupling import decoupling_matrix

    pl = Platform.from_calibration()
    p = params_vector(pl.with_payload_scale(*scales))
    M, Hp = core.home_mass_hp(p)
    B = np.linalg.solve(M, Hp)
    B_ref = decoupling_matrix(pl, *scales)
    assert np.abs(B - B_ref).max() <= REL_FUNCTIONS * np.abs(B_ref).max()


def test_initial_state_matches_the_fmu(core):
    rng = np.random.default_rng(7)
    for _ in range(10):
        pose = np.concatenate([rng.uniform(-5e-3, 5e-3, 3), rng.uniform(-0.1, 0.1, 3)])
        rate = rng.normal(0, 0.1, 6)
        ref = np.concatenate([pose, rate[:3], omega_matrix(pose[3:]) @ rate[3:]])  # StewartPlatform._initial_state
        np.testing.assert_allclose(core.initial_state(pose, rate), ref, rtol=1e-15, atol=1e-18)


# ---------------------------------------------------------------------- the step
def step_inputs(k: int, rng_state) -> np.ndarray:
    """The FMU's 42 inputs at step k: a multi-axis sine base motion with exact
    derivatives up to snap, leg forces and a wrench that vary from step to step."""
    amp, w, ph, Fa0, wr0 = rng_state
    t = k * H
    s = np.sin(w * t + ph)
    c = np.cos(w * t + ph)
    pose, vel, acc, jerk, snap = amp * s, amp * w * c, -amp * w**2 * s, -amp * w**3 * c, amp * w**4 * s
    Fa = Fa0 * np.cos(0.7 * w * t)
    wrench = wr0 * np.sin(1.3 * w * t)
    return np.concatenate([Fa, wrench, pose, vel, acc, jerk, snap])


@pytest.mark.parametrize("substeps", [1, 4], ids=["rk4x1", "rk4x4"])
def test_step_matches_rk4_step_over_200_steps(core, platform_case, substeps):
    name, pl = platform_case
    dyn, p = Dynamics(pl), params_vector(pl)
    rng = np.random.default_rng(zlib.crc32(f"{name}/{substeps}".encode()))
    drive = (np.concatenate([rng.uniform(0.5e-3, 2e-3, 3), rng.uniform(5e-3, 2e-2, 3)]), rng.uniform(30, 400, 6),
             rng.uniform(0, 2 * np.pi, 6), rng.normal(0, 20, 6), rng.normal(0, 2, 6))
    X0 = np.concatenate([rng.uniform(-2e-3, 2e-3, 3), rng.uniform(-0.02, 0.02, 3), rng.normal(0, 0.02, 6)])
    Xr, Xc, y = X0.copy(), X0.copy(), np.empty(30)
    xs_r, xs_c, ys_r, ys_c = [], [], [], []
    for k in range(200):
        u = step_inputs(k, drive)
        base = BaseMotion(*(u[12 + 6 * i:18 + 6 * i].copy() for i in range(5)))
        Xr = rk4_step(dyn, Xr, H, substeps, base, u[0:6].copy(), u[6:12].copy())
        ys_r.append(dyn.outputs(Xr, base.taylor(H), u[0:6], u[6:12]))
        assert core.step(Xc, y, u, p, H, substeps)
        xs_r.append(Xr)
        xs_c.append(Xc.copy())
        ys_c.append(y.copy())
    rel_x = block_rel(np.array(xs_c), np.array(xs_r))
    rel_y = block_rel(np.array(ys_c), np.array(ys_r))
    assert rel_x.max() < REL_STEPS, f"state: relative difference per 3-vector {rel_x}"
    assert rel_y.max() < REL_STEPS, f"outputs: relative difference per 3-vector {rel_y}"
    assert np.abs(np.array(xs_r)[:, :3]).max() > 1e-4  # it moved


def test_step_refuses_divergence_and_leaves_the_state(core):
    pl = Platform.from_calibration()
    p = params_vector(pl)
    X = np.concatenate([np.full(3, 1e-3), np.zeros(9)])
    y = np.full(30, 7.0)
    u = np.zeros(42)
    X_before = X.copy()
    assert not core.step(X, y, u, p, H, 1, limit2=1e-8)  # beyond 0.1 mm
    np.testing.assert_array_equal(X, X_before)
    np.testing.assert_array_equal(y, 7.0)
    u[14] = np.nan
    assert not core.step(X, y, u, p, H, 1)
    np.testing.assert_array_equal(X, X_before)
    with pytest.raises(ValueError, match="substeps"):
        core.step(X, y, np.zeros(42), p, H, 0)


# ---------------------------------------------------------------------- the Python FMU's nonlinear mode
@pytest.fixture(scope="module")
def slave_class():
    for d in (ROOT / "fmus" / "common", ROOT / "fmus" / "plant"):
        if str(d) not in sys.path:
            sys.path.insert(0, str(d))
    import StewartPlatform

    return StewartPlatform


def make_slave(module, resources, substeps=1):
    s = module.StewartPlatform(instance_name="plant", resources=str(resources))
    s.set_string([s.vr("solver.mode")], ["nonlinear"])
    s.set_integer([s.vr("solver.substeps")], [substeps])
    s.enter_initialization_mode()
    s.set_real([s.vr(f"initial.pose[{i + 1}]") for i in range(6)], [1e-3, -5e-4, 2e-4, 4e-3, -2e-3, 1e-3])
    s.exit_initialization_mode()
    return s


@pytest.mark.parametrize("substeps", [1, 4], ids=["rk4x1", "rk4x4"])
def test_slave_nonlinear_mode_uses_the_library_in_its_resources(slave_class, core_path, tmp_path, substeps):
    with_core = tmp_path / "with"
    with_core.mkdir()
    shutil.copy(core_path, with_core / "stewart_plant_core.so")
    c = make_slave(slave_class, with_core, substeps)
    n = make_slave(slave_class, tmp_path, substeps)
    assert c._core_step is not None and n._core_step is None
    assert "compiled C" in c.log_queue[-1].msg and "numpy" in n.log_queue[-1].msg
    outs = [c.vr(nm) for nm in c.names_in(c.y_slice)]
    rng = np.random.default_rng(3)
    drive = (np.concatenate([np.full(3, 1e-3), np.full(3, 1e-2)]), rng.uniform(30, 300, 6),
             rng.uniform(0, 6, 6), rng.normal(0, 20, 6), rng.normal(0, 2, 6))
    assert c.names_in(c.u_slice) == INPUT_ORDER  # the u[42] of plant_core.h
    yc, yn = [], []
    state = None
    for k in range(100):
        u = step_inputs(k, drive)
        for s in (c, n):
            s.set_real([s.vr(nm) for nm in INPUT_ORDER], list(u))
            assert s.do_step(k * H, H)
        yc.append(c.get_real(outs))
        yn.append(n.get_real(outs))
        if k == 49:
            state = c._get_fmu_state()
    rel = block_rel(np.array(yc), np.array(yn))
    assert rel.max() < REL_STEPS, f"slave outputs, compiled against numpy: {rel}"
    # state restore lands in the array the compiled core steps (in place)
    X_at_end = c.X.copy()
    c._set_fmu_state(state)
    for k in range(50, 100):
        c.set_real([c.vr(nm) for nm in INPUT_ORDER], list(step_inputs(k, drive)))
        assert c.do_step(k * H, H)
    np.testing.assert_array_equal(c.X, X_at_end)


def test_slave_hook_false_forces_numpy(slave_class, core_path, tmp_path, monkeypatch):
    shutil.copy(core_path, tmp_path / "stewart_plant_core.so")
    monkeypatch.setattr(slave_class, "PLANT_CORE_LIBRARY", False)
    s = make_slave(slave_class, tmp_path)
    assert s._core_step is None and "PLANT_CORE_LIBRARY is False" in s.log_queue[-1].msg
    monkeypatch.setattr(slave_class, "PLANT_CORE_LIBRARY", str(core_path))
    s = make_slave(slave_class, tmp_path / "nowhere")
    assert s._core_step is not None and str(core_path) in s.log_queue[-1].msg


def fmu_variant(src: Path, dst: Path, library: Path | None) -> Path:
    """A copy of the FMU ``src`` without any plant core in its resources, plus ``library``
    as ``resources/stewart_plant_core.so`` if given."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if not item.filename.startswith("resources/stewart_plant_core"):
                zout.writestr(item, zin.read(item.filename))
        if library is not None:
            zout.write(library, "resources/stewart_plant_core.so")
    return dst


@pytest.mark.fmu
def test_fmu_with_the_library_in_its_resources(build, core_path, tmp_path):
    """The built FMU with the library in resources/: nonlinear mode under fmpy gives
    the outputs of the same FMU without it (numpy), and each says which it uses."""
    import ctypes

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    built = build("StewartPlatform")
    variants = {"compiled": fmu_variant(built, tmp_path / "compiled.fmu", core_path),
                "numpy": fmu_variant(built, tmp_path / "numpy.fmu", None)}
    md = read_model_description(built)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outs = [vr[v.name] for v in md.modelVariables if v.causality == "output"]
    drive = (np.full(6, 1e-3), np.linspace(50, 300, 6), np.zeros(6), np.full(6, 10.0), np.ones(6))
    logs, results = {}, {}
    for label, path in variants.items():
        messages = logs[label] = []

        def logger(component, instance, status, category, message, messages=messages):
            messages.append(message.decode() if isinstance(message, bytes) else str(message))

        f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="StewartPlatform",
                      instanceName=label)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: ctypes.c_void_p(0))
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: None)
        f._callbacks = callbacks  # keep alive
        f.instantiate(loggingOn=True, callbacks=callbacks)
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.setString([vr["solver.mode"]], ["nonlinear"])
        f.exitInitializationMode()
        ys = []
        for k in range(100):
            f.setReal([vr[n] for n in INPUT_ORDER], list(step_inputs(k, drive)))
            f.doStep(k * H, H)
            ys.append(f.getReal(outs))
        results[label] = np.array(ys)
        f.terminate()
        f.freeInstance()
    assert any("compiled C" in m for m in logs["compiled"]), logs["compiled"]
    assert any("in numpy" in m for m in logs["numpy"]), logs["numpy"]
    rel = block_rel(results["compiled"], results["numpy"])
    assert rel.max() < REL_STEPS, f"FMU outputs, compiled against numpy: {rel}"
