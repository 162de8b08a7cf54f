"""Independent check of ``stewart_model``'s plant dynamics against MuJoCo.

The MuJoCo model (:mod:`stewart_cosim.independent.mujoco_stewart`) is built from the platform parameters only:
payload on a free joint, twelve leg bodies on ball and slide joints, the six loops
closed by ``connect`` equality constraints; MuJoCo's own multibody algorithms do the
dynamics. What is compared, and the bands (measured values in the docstrings):

* modal frequencies of the linearised models (undamped and damped, plus damping
  ratios), continuous linearisation of ``mj_forward`` and ``mjd_transitionFD``;
* instantaneous payload accelerations at random states, including leg forces,
  external wrench, gravity and a moving base (rigid loop closures: KKT solve from
  MuJoCo's mass matrix, bias forces and constraint Jacobian);
* free responses after an initial payload offset (nonlinear models, 0.3 s);
* responses to a prescribed sine base acceleration in x and in pitch (0.3 s):
  these exercise the base-coupling terms, which the fixed-base checks do not;
* the passive transmissibility, base x and base pitch to all six payload outputs, at
  eight frequencies from 1 to 3000 rad/s (the resonances and the plateau), by MuJoCo
  sine drives fitted for their steady state
  (:mod:`stewart_cosim.independent.transmissibility`), against our linearised plant.

Where the two differ at all, the difference is MuJoCo's loop-closure softness
(solref time constant 1e-4 s): it shrinks as the time constant squared
(:func:`test_residual_is_constraint_softness`).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from stewart_cosim.independent.mujoco_stewart import TIMECONST, MujocoStewart, cardan_from_matrix, softness_study  # noqa: E402
from stewart_model import BaseMotion, Dynamics, Platform  # noqa: E402
from stewart_model.integrate import rk4_step  # noqa: E402
from stewart_model.kinematics import inverse_kinematics  # noqa: E402
from stewart_model.linearize import linearize, modes  # noqa: E402
from stewart_model.rotations import rotation  # noqa: E402

#: the brief's modal contract
MODAL_RTOL = 1e-2
#: what this pair of models actually achieves (measured 1.1e-7; MuJoCo's constraint
#: softness, which scales as timeconst^2); transitionFD with the Euler integrator
#: adds the integrator's O(omega dt) damping error (measured 1.9e-5)
MODAL_RTOL_TIGHT = {"forward": 1e-5, "transition": 1e-4}
#: free and base responses: max deviation over 0.3 s relative to the initial offset
#: (free) or to the largest payload deflection from the base (base motion), rotations
#: and translations separately. Measured 3.6e-7 to 5.4e-6 (softness-limited: it scales
#: as timeconst^2; our RK4 at 2e-4 s contributes <= 1.4e-7, MuJoCo's RK4 at 2e-5 s
#: nothing visible). The 1e-4 band is ~20x the worst measurement and 200x tighter
#: than a 2 % band.
RESPONSE_BAND = 1e-4
#: instantaneous accelerations (rigid closures): rounding and the finite-difference
#: J_dot v; measured <= 5e-13 relative
ACCEL_RTOL = 1e-8

DURATION = 0.3
SAMPLE_DT = 2e-4  # also our RK4 step (its error at 1e-4 vs 5e-5 s: 4e-12 m)


@pytest.fixture(scope="module")
def platform() -> Platform:
    return Platform.from_calibration()


def _undamped(p: Platform) -> Platform:
    return replace(p, legs=replace(p.legs, damping=np.zeros(6)))


def _table(rows, header) -> str:
    w = [max(len(str(h)), 12) for h in header]
    line = "  ".join(f"{h:>{n}}" for h, n in zip(header, w))
    out = [line]
    for r in rows:
        out.append("  ".join(f"{c:>{n}.8g}" if isinstance(c, float) else f"{str(c):>{n}}" for c, n in zip(r, w)))
    return "\n".join(out)


# ---------------------------------------------------------------------- conventions
def test_model_conventions(platform):
    """Home is unloaded and consistent; the inverse kinematics, the payload pose read
    back and the base hinge chain follow INTERFACE.md (R = Rz Ry Rx)."""
    ms = MujocoStewart(platform, moving_base=True)
    d = ms.data
    viol, vviol = ms.set_state(np.zeros(6))
    assert viol < 1e-14 and vviol == 0.0
    assert np.max(np.abs(d.qfrc_spring)) == 0.0, "springref: the leg springs must be unloaded at home"
    np.testing.assert_allclose(ms.leg_lengths(), platform.legs.free_length, rtol=0, atol=1e-15)

    rng = np.random.default_rng(7)
    for _ in range(5):
        pose = np.r_[rng.normal(0, 3e-3, 3), rng.normal(0, 2e-2, 3)]
        bpose = np.r_[rng.normal(0, 3e-3, 3), rng.normal(0, 2e-2, 3)]
        viol, _ = ms.set_state(pose, base_pose=bpose)
        assert viol < 1e-12, f"loop closures violated by {viol:.3g} m after inverse kinematics"
        np.testing.assert_allclose(ms.payload_pose(), pose, rtol=0, atol=1e-14)
        np.testing.assert_allclose(ms.base_pose(), bpose, rtol=0, atol=1e-14)
        xb = d.xmat[ms.base_body].reshape(3, 3)
        np.testing.assert_allclose(xb, rotation(bpose[3:]), rtol=0, atol=1e-14)
        np.testing.assert_allclose(d.xpos[ms.base_body], bpose[:3], rtol=0, atol=1e-15)
        np.testing.assert_allclose(cardan_from_matrix(d.xmat[ms.payload_body]), pose[3:], rtol=0, atol=1e-14)
        kin = inverse_kinematics(platform.geometry, pose, bpose)
        np.testing.assert_allclose(ms.leg_lengths(), kin.lengths, rtol=0, atol=1e-14)


def test_leg_force_sign(platform):
    """A positive motor force on a slide joint extends that leg (INTERFACE.md), and
    the payload's initial acceleration matches ours (soft constraints: to 1e-3)."""
    dyn = Dynamics(platform)
    ms = MujocoStewart(platform, motors=True)
    for i in range(6):
        ms.set_state(np.zeros(6))
        Fa = np.zeros(6)
        Fa[i] = 10.0
        ms.data.ctrl[:] = Fa
        mujoco.mj_forward(ms.model, ms.data)
        a_mj = np.r_[ms.data.qacc[0:3], ms.data.qacc[3:6]]  # at home P axes = O axes
        a_us = dyn.twist_rates(np.zeros(12), BaseMotion.at_rest(), Fa, np.zeros(6))
        np.testing.assert_allclose(a_mj, a_us, rtol=0, atol=1e-3 * np.max(np.abs(a_us)))
        for _ in range(100):  # 2 ms
            mujoco.mj_step(ms.model, ms.data)
        dl = ms.leg_lengths() - platform.legs.free_length
        assert dl[i] > 0 and dl[i] == dl.max(), f"leg {i + 1}: +10 N gave length changes {dl}"


# ---------------------------------------------------------------------- modes
@pytest.mark.parametrize(
    "damped, method",
    [(False, "forward"), (True, "forward"), (True, "transition")],
    ids=["undamped", "damped", "damped-transitionFD-euler"],
)
def test_modal_frequencies(platform, damped, method):
    p = platform if damped else _undamped(platform)
    ours = modes(linearize(Dynamics(p)))
    kw = {"integrator": "Euler", "timestep": 1e-5} if method == "transition" else {}
    mj, info = MujocoStewart(p, damping=damped, **kw).modes(method=method)
    rows, worst, worst_z = [], 0.0, 0.0
    for o, m in zip(ours, mj):
        rel = m.frequency / o.frequency - 1.0
        zrel = (m.damping_ratio / o.damping_ratio - 1.0) if damped else 0.0
        worst, worst_z = max(worst, abs(rel)), max(worst_z, abs(zrel))
        rows.append((o.label, m.label, o.frequency, m.frequency, f"{100 * rel:+.2e} %", o.damping_ratio, m.damping_ratio))
    msg = (
        f"\n{_table(rows, ['ours', 'mujoco', 'ours [rad/s]', 'mujoco [rad/s]', 'diff', 'zeta ours', 'zeta mujoco'])}"
        f"\nconstraint modes: {info['n_constraint']} eigenvalues, |lambda| >= {info['constraint_min']:.4g} rad/s;"
        f" leg spins: {info['n_spin']}, |lambda| <= {info['spin_max']:.2g} rad/s"
        f"\nworst frequency difference {worst:.3g}, worst damping-ratio difference {worst_z:.3g} (relative)"
    )
    print(msg)
    assert [o.label for o in ours] == [m.label for m in mj], msg
    assert worst < MODAL_RTOL, msg
    assert worst < MODAL_RTOL_TIGHT[method], msg
    if damped:
        assert worst_z < MODAL_RTOL_TIGHT[method], msg
    # the constraint modes must sit far above the platform's
    assert info["constraint_min"] > 40 * ours[-1].frequency, msg


def test_residual_is_constraint_softness(platform):
    """The tiny modal differences shrink as the loop closures stiffen (~timeconst^2):
    what remains is MuJoCo's constraint softness, not a difference of physics."""
    p = _undamped(platform)
    ours = np.array([o.frequency for o in modes(linearize(Dynamics(p)))])
    rows, errs = [], []
    for tc, mj in softness_study(p, timeconsts=(4e-4, 2e-4, TIMECONST, TIMECONST / 2)).items():
        err = float(np.max(np.abs(np.array(mj) / ours - 1.0)))
        errs.append(err)
        rows.append((tc, *mj, err))
    msg = "\n" + _table(rows, ["timeconst [s]"] + [f"mode {k + 1}" for k in range(6)] + ["max rel diff"])
    msg += "\nours: " + " ".join(f"{f:.10g}" for f in ours)
    print(msg)
    assert all(b < a for a, b in zip(errs, errs[1:])), msg
    assert errs[0] / errs[2] > 8.0, msg  # ~16 for a timeconst^2 law over a factor 4


# ---------------------------------------------------------------------- accelerations
def _random_states():
    rng = np.random.default_rng(2024)
    pose = lambda s, r: np.r_[rng.normal(0, s, 3), rng.normal(0, r, 3)]  # noqa: E731
    cases = {
        "static-offset": dict(pose=pose(3e-3, 1e-2), twist=np.zeros(6)),
        "moving-payload": dict(pose=pose(3e-3, 1e-2), twist=pose(0.05, 0.5)),
        "forces+wrench": dict(pose=pose(3e-3, 1e-2), twist=pose(0.05, 0.5), Fa=rng.normal(0, 20, 6), wrench=rng.normal(0, 5, 6)),
        "gravity": dict(pose=pose(3e-3, 1e-2), twist=pose(0.05, 0.5), gravity=True),
        "base-translating": dict(
            pose=pose(3e-3, 1e-2), twist=pose(0.05, 0.5),
            base=BaseMotion(np.r_[rng.normal(0, 3e-3, 3), 0, 0, 0], np.r_[rng.normal(0, 0.05, 3), 0, 0, 0],
                            np.r_[rng.normal(0, 2, 3), 0, 0, 0]),
        ),
        "base-rotating": dict(pose=pose(3e-3, 1e-2), twist=pose(0.05, 0.5), base=BaseMotion(pose(3e-3, 1e-2), pose(0.05, 0.5), pose(2, 10))),
        "everything": dict(pose=pose(3e-3, 1e-2), twist=pose(0.05, 0.5), base=BaseMotion(pose(3e-3, 1e-2), pose(0.05, 0.5), pose(2, 10)),
                           Fa=rng.normal(0, 20, 6), wrench=rng.normal(0, 5, 6), gravity=True),
    }
    return cases


_STATES = _random_states()


@pytest.mark.parametrize("case", list(_STATES), ids=list(_STATES))
def test_instantaneous_accelerations(platform, case):
    """Payload twist rates at one state: mass matrix, velocity-product, gravity,
    leg-force, wrench and base-coupling terms, each to rounding."""
    c = _STATES[case]
    p = replace(platform, gravity=np.array([0.3, -0.5, -9.81])) if c.get("gravity") else platform
    base = c.get("base")
    Fa = c.get("Fa", np.zeros(6))
    wrench = c.get("wrench", np.zeros(6))
    ms = MujocoStewart(p, moving_base=base is not None)
    a_mj = ms.rigid_accelerations(c["pose"], c["twist"], base, Fa, wrench)
    a_us = Dynamics(p).twist_rates(np.r_[c["pose"], c["twist"]], base or BaseMotion.at_rest(), Fa, wrench)
    rel = float(np.max(np.abs(a_mj - a_us)) / np.max(np.abs(a_us)))
    msg = f"\n{case}: relative difference {rel:.3g}\n" + _table(
        [("ours", *a_us), ("mujoco", *a_mj)], ["", "vx_dot", "vy_dot", "vz_dot", "wx_dot", "wy_dot", "wz_dot"]
    )
    print(msg)
    assert rel < ACCEL_RTOL, msg


# ---------------------------------------------------------------------- free response
def _ours_free(p: Platform, pose0, duration=DURATION, h=SAMPLE_DT):
    dyn = Dynamics(p)
    X = np.r_[pose0, np.zeros(6)]
    z, rest = np.zeros(6), BaseMotion.at_rest()
    out = [X[:6]]
    for _ in range(int(round(duration / h))):
        X = rk4_step(dyn, X, h, 1, rest, z, z)
        out.append(X[:6])
    return np.array(out)


def _deviation(mj, ours, ref_t, ref_r):
    dev = np.abs(mj - ours)
    return float(dev[:, :3].max() / ref_t), float(dev[:, 3:].max() / ref_r), dev.max(axis=0)


FREE_CASES = {
    "x1mm+pitch5mrad-damped": (np.array([1e-3, 0, 0, 0, 5e-3, 0]), True),
    "x1mm+pitch5mrad-undamped": (np.array([1e-3, 0, 0, 0, 5e-3, 0]), False),
    "all-axes-damped": (np.array([1e-3, -0.7e-3, 0.5e-3, 3e-3, 5e-3, -4e-3]), True),
    # large: here the linearised model is 13-17 % off the nonlinear one after 0.3 s,
    # so this case checks the nonlinear terms over time
    "large-all-axes-undamped": (np.array([5e-3, -4e-3, 3e-3, 2e-2, 3e-2, -2.5e-2]), False),
}


@pytest.mark.parametrize("case", list(FREE_CASES), ids=list(FREE_CASES))
def test_free_response(platform, case):
    pose0, damped = FREE_CASES[case]
    p = platform if damped else _undamped(platform)
    ours = _ours_free(p, pose0)
    r = MujocoStewart(p, damping=damped).simulate(pose0, DURATION, SAMPLE_DT)
    ref_t, ref_r = np.linalg.norm(pose0[:3]), np.linalg.norm(pose0[3:])
    dt_rel, dr_rel, dev = _deviation(r.pose, ours, ref_t, ref_r)
    msg = (
        f"\n{case}: max deviation over {DURATION} s: translation {dt_rel:.3g} of {ref_t * 1e3:.3g} mm, "
        f"rotation {dr_rel:.3g} of {ref_r * 1e3:.3g} mrad (band {RESPONSE_BAND:g}); "
        f"largest loop-closure violation {r.max_violation:.2g} m\n"
        + _table([("max |dev|", *dev), ("max |ours|", *np.abs(ours).max(axis=0))], ["", "x", "y", "z", "phi", "theta", "psi"])
    )
    print(msg)
    assert dt_rel < RESPONSE_BAND and dr_rel < RESPONSE_BAND, msg


# ---------------------------------------------------------------------- base motion
BASE_W = 80.0  # rad/s, between the first two mode groups


def _base_motion(axis, a0):
    """Base pose component ``axis`` with acceleration a0 sin(w t), starting at rest."""
    w = BASE_W

    def motion(t):
        p, v, a = np.zeros(6), np.zeros(6), np.zeros(6)
        p[axis] = a0 / w * (t - np.sin(w * t) / w)
        v[axis] = a0 / w * (1.0 - np.cos(w * t))
        a[axis] = a0 * np.sin(w * t)
        return BaseMotion(p, v, a)

    return motion


def _ours_base(p: Platform, motion, duration=DURATION, h=SAMPLE_DT):
    """Classical RK4 with the exact base motion at each stage time (this checks the
    dynamics, not the plant's Taylor hold)."""
    dyn = Dynamics(p)
    z = np.zeros(6)

    def f(t, X):
        return dyn.derivative(X, motion(t), z, z)

    X = np.zeros(12)
    out = [X[:6]]
    for k in range(int(round(duration / h))):
        t = k * h
        k1 = f(t, X)
        k2 = f(t + h / 2, X + h / 2 * k1)
        k3 = f(t + h / 2, X + h / 2 * k2)
        k4 = f(t + h, X + h * k3)
        X = X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(X[:6])
    return np.array(out)


BASE_CASES = {"base-x-accel-1m/s2": (0, 1.0), "base-pitch-accel-5rad/s2": (4, 5.0)}


@pytest.mark.parametrize("case", list(BASE_CASES), ids=list(BASE_CASES))
def test_base_motion_response(platform, case):
    axis, a0 = BASE_CASES[case]
    motion = _base_motion(axis, a0)
    ours = _ours_base(platform, motion)
    ms = MujocoStewart(platform, moving_base=True)
    r = ms.simulate(np.zeros(6), DURATION, SAMPLE_DT, base_acceleration=lambda t: motion(t).acceleration)
    base = np.array([motion(t).pose for t in r.t])
    defl = ours - base  # payload displacement relative to the base's (pose components)
    ref_t, ref_r = np.abs(defl[:, :3]).max(), np.abs(defl[:, 3:]).max()
    dt_rel, dr_rel, dev = _deviation(r.pose, ours, ref_t, ref_r)
    base_err = np.abs(r.base_pose - base).max(axis=0)
    msg = (
        f"\n{case} (w = {BASE_W} rad/s): max deviation over {DURATION} s: translation {dt_rel:.3g} of the "
        f"largest deflection {ref_t * 1e3:.3g} mm, rotation {dr_rel:.3g} of {ref_r * 1e3:.3g} mrad "
        f"(band {RESPONSE_BAND:g})\nMuJoCo base: acceleration tracking {r.base_tracking_error:.2g} (relative), "
        f"pose error {base_err.max():.2g}; largest loop-closure violation {r.max_violation:.2g} m\n"
        + _table(
            [("max |dev|", *dev), ("max |deflection|", *np.abs(defl).max(axis=0)), ("max |base pose|", *np.abs(base).max(axis=0))],
            ["", "x", "y", "z", "phi", "theta", "psi"],
        )
    )
    print(msg)
    assert r.base_tracking_error < 1e-6, msg
    assert dt_rel < RESPONSE_BAND and dr_rel < RESPONSE_BAND, msg


# ---------------------------------------------------------------------- transmissibility
from stewart_cosim.independent import transmissibility as mjt  # noqa: E402
from stewart_cosim.experiments.passive import plateau  # noqa: E402

#: column difference relative to the driven output's magnitude; measured 2.8e-7 to 2.0e-4
#: (the worst: pitch at 60.6 rad/s, on the lightly damped x mode through the x+theta
#: coupling; every other point <= 2.8e-5): the band is 5x the worst point
TRANSMISSIBILITY_BAND = 1e-3


@pytest.fixture(scope="module")
def mujoco_modes(platform):
    return mjt._eigenvalues(platform)


TRANSMISSIBILITY_CASES = [(axis, w) for axis in (0, 4) for w in mjt.FREQUENCIES]
#: the points of the default run: both resonances, the roll-off and the high end of each axis (the
#: others are marked slow: the same check, `python -m pytest -m slow tests/independent`)
DEFAULT_POINTS = {(0, 1.0), (0, 60.6), (0, 116.0), (0, 1000.0), (4, 60.6), (4, 116.0), (4, 3000.0)}


@pytest.mark.parametrize("axis, w", [
    pytest.param(a, w, id=f"{'x' if a == 0 else 'theta'}-{w:g}rad/s",
                 marks=() if (a, w) in DEFAULT_POINTS else pytest.mark.slow) for a, w in TRANSMISSIBILITY_CASES])
def test_moving_base_transmissibility(platform, mujoco_modes, axis, w):
    """MuJoCo's passive transmissibility column at one frequency equals our linearised plant's."""
    point = mjt.mujoco_transmissibility(platform, axis, w, _modes=mujoco_modes)
    c = mjt.compare(platform, point)
    msg = (f"\naxis {axis} at {w:g} rad/s: MuJoCo {c['mujoco_dB']:.5f} dB {c['mujoco_phase_deg']:.4f} deg, ours "
           f"{c['ours_dB']:.5f} dB {c['ours_phase_deg']:.4f} deg; column difference {c['column_rel_error']:.3g} "
           f"(band {TRANSMISSIBILITY_BAND:g}); fit residual {c['fit_residual']:.2g}, base tracking "
           f"{c['base_tracking_error']:.2g}, {c['simulated_s']:g} s simulated")
    print(msg)
    assert point.base_tracking_error < 1e-5, msg
    assert c["column_rel_error"] < TRANSMISSIBILITY_BAND, msg


def test_plateau_reached_in_mujoco(platform, mujoco_modes):
    """At 3000 rad/s MuJoCo's x transmissibility sits on the plateau C A B_a of our model (-10.6 dB),
    within what the remaining roll-off towards it leaves (ours at 3000 rad/s against the limit)."""
    point = mjt.mujoco_transmissibility(platform, 0, 3000.0, _modes=mujoco_modes)
    lin = linearize(Dynamics(platform))
    limit = plateau(lin)
    ours = mjt.analytic_transmissibility(platform, 0, [3000.0])[0, 0]
    left = abs(ours - limit)
    msg = (f"\nMuJoCo at 3000 rad/s: {point.T[0].real:+.6f} {point.T[0].imag:+.6f}j; plateau {limit:+.6f}; "
           f"ours {ours.real:+.6f} {ours.imag:+.6f}j")
    print(msg)
    assert abs(point.T[0] - limit) < left + TRANSMISSIBILITY_BAND * abs(limit), msg
    assert point.T[0].real < 0  # antiphase: the legs' inertia, not the springs
