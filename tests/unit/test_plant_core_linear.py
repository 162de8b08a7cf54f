"""The plant core's linear mode (``plant_core_*`` of ``fmus/native/plant_core.h``) against numpy.

The Python plant FMU builds its linear model in the compiled core when the FMU carries
it: the static equilibrium (Newton), the linearization (forward-mode derivatives of the
generated dynamics), the exact discretisation ``W`` (a Pade-13 matrix exponential) and
the step ``[x_next; y] = W [x; u; 1]``, all in C loops with a fixed order of operations
and no BLAS, so that the FMU's numbers do not depend on the BLAS kernel a process picks.
The numpy modules (:mod:`stewart_model.linearize`, ``scipy.linalg.expm``) are the
reference; here every C function is held against them on the calibrated platform and on
perturbed ones, with and without gravity.

Agreement is relative to the largest magnitude of the reference (per matrix, or per
3-vector of one unit for trajectories, as in ``test_codegen.py``). Measured on the
platforms below: equilibrium 4e-14 (Newton's last step), A, B, C, D 1.4e-15, W 3.3e-15
at 0.5 ms (1.2e-12 at 10 ms), expm 4e-15; 2000 linear steps on one W 3e-14 (the order of
the sums), and with the model and W from C 1.2e-12 (W's 1e-15 carried by the lightly
damped modes; a random 1-ulp change of W moves numpy's own run by 4e-14).
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from stewart_cosim.build import compile_plant_core
from stewart_model import BaseMotion, Dynamics
from stewart_model.linearize import N_HOLD_INPUT, DiscreteLinearPlant, equilibrium, linearize

pytest.importorskip("casadi", reason="generating the plant's C needs CasADi (pip install casadi)")

from stewart_model import codegen  # noqa: E402
from stewart_model.codegen import W_SHAPE, PlantCore, params_vector  # noqa: E402
from stewart_ladrc.decoupling import decoupling_matrix  # noqa: E402
from test_codegen import block_rel, perturbed_platform  # noqa: E402

H = 5e-4
REL_MODEL = 1e-13  # one linearization, one W
REL_EQUILIBRIUM = 1e-12  # Newton's last step rounds differently in each
REL_STEP = 1e-12  # 2000 linear steps of one W: only the sums' order differs
REL_STEPS = 5e-12  # 2000 linear steps of the C model's W against numpy's (W differ by ~1e-15)
CASES = [(0, True), (0, False), (1, True), (2, False), (3, True)]
IDS = [f"seed{s}-{'g' if g else 'nog'}" for s, g in CASES]


@pytest.fixture(scope="module")
def core(tmp_path_factory):
    from cosim.fmi.compile import CompilerNotFound

    try:
        return PlantCore(compile_plant_core(tmp_path_factory.mktemp("plant_core")))
    except CompilerNotFound as e:
        pytest.skip(f"no C compiler to build the generated plant core: {e}")


def rel(a, ref):
    scale = np.abs(ref).max()
    return float(np.abs(np.asarray(a) - ref).max() / (scale if scale > 0 else 1.0))


@pytest.fixture(scope="module", params=CASES, ids=IDS)
def case(request, core):
    seed, gravity = request.param
    pl = perturbed_platform(seed, gravity)
    dyn, p = Dynamics(pl), params_vector(pl)
    xe = equilibrium(dyn)
    return pl, dyn, p, xe, linearize(dyn, xe), core.linearize(xe, p)


def test_equilibrium_is_numpys(core, case):
    pl, dyn, p, xe, _, _ = case
    xc = core.equilibrium(p)
    assert np.all(xc[6:] == 0.0)  # at rest
    assert rel(xc, xe) < REL_EQUILIBRIUM if np.any(xe) else np.all(xc == 0.0)
    # and it is an equilibrium: the residual test numpy's Newton stops on
    scale = max(1.0, float(np.abs(dyn.g).max()))
    rest = np.zeros(6)
    def residual(x):
        return float(np.abs(dyn.twist_rates(x, BaseMotion.at_rest(), rest, rest)).max())

    # Newton stops at the tolerance or when its step reaches rounding (1e-15 m): as close as numpy's
    assert residual(xc) < max(1e-13 * scale, 4 * residual(xe))


def test_linearization_is_numpys(case):
    *_, ln, lc = case
    for name in "ABCD":
        assert rel(getattr(lc, name), getattr(ln, name)) < REL_MODEL, name
    np.testing.assert_array_equal(lc.x0, ln.x0)
    np.testing.assert_array_equal(lc.u0, ln.u0)
    scale = max(1.0, float(np.abs(case[1].g).max()))
    assert np.abs(lc.f0 - ln.f0).max() < 2e-12 * scale  # two equilibrium residuals
    # y0: the accelerations (outputs 12..17) are the equilibrium's residual, the rest its pose
    acc = slice(12, 18)
    assert np.abs(lc.y0[acc] - ln.y0[acc]).max() < 2e-11 * scale
    rest = np.r_[0:12, 18:30]
    assert block_rel(lc.y0[rest], ln.y0[rest]).max() < REL_EQUILIBRIUM


def test_linearization_away_from_equilibrium(core, rng):
    pl = perturbed_platform(4, True)
    dyn, p = Dynamics(pl), params_vector(pl)
    x0 = np.concatenate([rng.normal(0, 2e-3, 6), rng.normal(0, 1e-2, 6)])
    u0 = np.concatenate([rng.normal(0, 20, 6), rng.normal(0, 2, 6), rng.normal(0, 1e-3, 6), rng.normal(0, 1e-2, 6),
                         rng.normal(0, 1.0, 6)])
    ln, lc = linearize(dyn, x0, u0), core.linearize(x0, p, u0)
    for name in ("A", "B", "C", "D", "f0", "y0"):
        assert rel(getattr(lc, name), getattr(ln, name)) < REL_MODEL, name


@pytest.mark.parametrize("h", [1e-4, H, 2e-3, 1e-2])
def test_discretization_is_scipys(core, case, h):
    *_, ln, lc = case
    W = core.discretize(lc, h)
    assert W.shape == W_SHAPE
    ref = DiscreteLinearPlant(ln, h).W
    nx = 12
    # both exponentials square ~log2(|G h|) times: their difference grows with h (1.2e-12 at 10 ms)
    tol = REL_MODEL * max(1.0, h / H)
    assert rel(W[:nx], ref[:nx]) < tol
    assert rel(W[nx:], ref[nx:]) < tol


@pytest.mark.parametrize("norm", [0.0, 1e-6, 1e-2, 0.5, 3.0, 40.0, 900.0])
def test_expm_is_scipys(core, norm):
    rng = np.random.default_rng(int(norm * 10) + 1)
    n = 9
    M = rng.normal(size=(n, n))
    M *= norm / max(np.abs(M).sum(axis=0).max(), 1e-300)  # 1-norm = norm
    E = core.expm(M)
    ref = scipy.linalg.expm(M)
    # expm is conditioned like exp(norm): the error grows with the squarings of both codes
    assert rel(E, ref) < 1e-14 * max(1.0, norm), (norm, rel(E, ref))
    if norm == 0.0:
        np.testing.assert_array_equal(E, np.eye(n))


def test_expm_refuses_what_it_cannot_form(core):
    M = np.eye(3)
    M[1, 2] = np.nan
    with pytest.raises(ValueError, match="plant_core_expm"):
        core.expm(M)
    with pytest.raises(ValueError, match="square"):
        core.expm(np.zeros((2, 3)))


def test_discretize_refuses_a_step_size_it_cannot_use(core, case):
    lc = case[-1]
    for h in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match="plant_core_discretize"):
            core.discretize(lc, h)


def test_linear_outputs_are_numpys(core, case, rng):
    *_, ln, lc = case
    dx, u = rng.normal(0, 1e-3, 12), rng.normal(0, 10, 30)
    assert block_rel(core.linear_outputs(lc, dx, u), ln.y0 + ln.C @ dx + ln.D @ u).max() < REL_MODEL


def run_linear(core, W, x0, inputs, limit2):
    xin = np.concatenate([x0, np.zeros(N_HOLD_INPUT), [1.0]])
    r = np.zeros(W_SHAPE[0])
    out = []
    for u in inputs:
        xin[12:12 + N_HOLD_INPUT] = u
        status = core.linear_step_raw(W.ctypes.data, xin.ctypes.data, r.ctypes.data, limit2)
        if status:
            return np.array(out), status, xin, r
        xin[:12] = r[:12]
        out.append(r.copy())
    return np.array(out), 0, xin, r


def drive(rng, n):
    """Forces, wrench and a base motion (pose .. snap) per step: (n, 42)."""
    k = np.arange(n)[:, None] * H
    w = rng.uniform(30, 300, 6)
    pose = 1e-4 * np.sin(w * k)
    return np.hstack([rng.normal(0, 20, (n, 6)), rng.normal(0, 2, (n, 6)), pose, 1e-4 * w * np.cos(w * k),
                      -w**2 * pose, -1e-4 * w**3 * np.cos(w * k), w**4 * pose])


def test_linear_steps_are_numpys(core, case, rng):
    *_, ln, lc = case
    W = core.discretize(lc, H)
    inputs = drive(rng, 2000)
    got, status, _, _ = run_linear(core, W, np.zeros(12), inputs, np.inf)
    assert status == 0 and got.shape == (2000, W_SHAPE[0])
    ref = DiscreteLinearPlant(ln, H)
    x, want = np.zeros(12), []
    for u in inputs:
        x, y = ref.step(x, u)
        want.append(np.concatenate([x, y]))
    want = np.array(want)
    # the step alone, on numpy's W: the sums' order is all that differs
    same_W, status, _, _ = run_linear(core, np.ascontiguousarray(ref.W), np.zeros(12), inputs, np.inf)
    assert status == 0
    assert block_rel(same_W, want).max() < REL_STEP
    # model, W and step in C: the lightly damped modes carry W's 1e-15 to ~1e-12 over 2000 steps
    assert block_rel(got, want).max() < REL_STEPS


def test_a_linear_step_that_leaves_the_workspace_changes_nothing(core, case):
    lc = case[-1]
    W = core.discretize(lc, H)
    big = np.zeros((1, N_HOLD_INPUT))
    big[0, :6] = 1e9  # forces that throw the payload out of the legs' reach in one step
    x0 = np.full(12, 1e-6)
    r0 = np.full(W_SHAPE[0], 7.0)
    xin = np.concatenate([x0, big[0], [1.0]])
    r = r0.copy()
    assert core.linear_step_raw(W.ctypes.data, xin.ctypes.data, r.ctypes.data, 0.05**2) != 0
    np.testing.assert_array_equal(r, r0)
    xin[12] = np.nan
    assert core.linear_step_raw(W.ctypes.data, xin.ctypes.data, r.ctypes.data, np.inf) != 0
    np.testing.assert_array_equal(r, r0)


def test_home_decoupling_is_numpys(core):
    for seed in (0, 1, 2):
        pl = perturbed_platform(seed, False)
        for ms, js in ((1.0, 1.0), (1.3, 0.7)):
            ref = decoupling_matrix(pl, ms, js)
            got = core.home_decoupling(params_vector(pl.with_payload_scale(ms, js)))
            assert rel(got, ref) < REL_MODEL, (seed, ms, js)
