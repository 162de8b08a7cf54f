"""The C LADRC core (``fmus/native/ladrc_core.c``) against the Python law and its FMU adapter.

The Python implementation is the reference: ``stewart_ladrc.law`` (``LADRCParams``,
``MimoLADRC``, ``validate_B``) for the numbers, and the adapter ``fmus/controller/LADRC.py``
(instantiated here as a plain Python object, no FMU build) for what one ``doStep`` does
and for the exact wording of every refusal. The C is compiled on this machine with
``cosim.fmi.compile.compile_shared`` and called through ctypes; its struct is mirrored by
``Core`` below (checked against ``ladrc_size()``).

Agreement target: 1e-12 of each signal's largest magnitude, per channel, over 2000
steps at h = 0.5 ms. The law's matrix products run in OpenBLAS on the Python side
(another summation order, fused multiply-adds), so bit identity is not expected, and the
observer's integrating z3 lets rounding differences accumulate over a run: measured
3e-16 (z1) to 1e-13 (u), as far as Python drifts from itself with another valid B^-1
(the "yardstick" printed with -s). With a force limit far too small for the disturbance
(deep saturation) the force differs by up to 4e-12 of u_max, 3e-14 of the command.
The gains, computed with the same libm calls in the same order, agree at 4 eps
(measured: bit-identical).

Also here: every refusal message against the adapter's (or validate_B's / LADRCParams')
text, the ordering of the checks, "a refused step changes nothing" (the struct's bytes),
state save/restore by memcpy and through MimoLADRC.get_state, and the number formatting
(Python's repr and '.6g', independent of the C locale).
"""
from __future__ import annotations

import ctypes
import functools
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from cosim.fmi import compile as native
from stewart_model import Platform
from stewart_model.params import ParameterError
from stewart_ladrc.decoupling import decoupling_matrix
from stewart_ladrc.law import LADRCParams, MimoLADRC, design, validate_B

ROOT = Path(__file__).resolve().parents[2]
NATIVE = ROOT / "fmus" / "native"
H = 5e-4  # the project's communication step [s]
N_STEPS = 2000
RTOL = 1e-12
EPS = np.finfo(float).eps
OBSERVERS = ("current", "predictive", "euler")
GAINS = ("pole-mapped", "continuous")
TUNABLE = ("omega_o", "omega_c", "xi", "b0", "u_max")
MSG_SIZE = 2048  # LADRC_MSG_SIZE

OK, BAD_PARAMETER, BAD_B, BAD_INITIAL_INPUT, NOT_READY = 0, 1, 2, 3, 4
ERROR_STEP_SIZE, DISCARD_INPUT, DISCARD_RETUNE, DISCARD_DIVERGED = 10, 11, 12, 13

c_double, c_int32 = ctypes.c_double, ctypes.c_int32


class Design(ctypes.Structure):
    _fields_ = [("omega_o", c_double), ("omega_c", c_double), ("xi", c_double), ("b0", c_double),
                ("u_max", c_double), ("Phi", c_double * 9), ("Gamma", c_double * 3), ("L", c_double * 3),
                ("kp", c_double), ("kd", c_double), ("M", c_double * 24)]


class Core(ctypes.Structure):
    """Mirror of ``struct ladrc_core`` (ladrc_core.h)."""
    _fields_ = [("h", c_double), ("B", c_double * 36), ("B_inv", c_double * 36), ("d", Design),
                ("pending", c_double * 5), ("z", c_double * 18), ("U", c_double * 6), ("y", c_double * 6),
                ("u_cmd", c_double * 6), ("u", c_double * 6), ("observer", c_int32), ("gains", c_int32),
                ("active", c_int32), ("configured", c_int32), ("initialized", c_int32),
                ("has_pending", c_int32), ("layout", c_int32), ("reserved", c_int32)]


# ----------------------------------------------------------------------------- fixtures
def load_library(out_dir):
    """Compile the core into ``out_dir`` (cached by source hash) and type its functions."""
    path = native.compile_shared([NATIVE / "ladrc_core.c"], out_dir, "ladrc_core", include_dirs=[NATIVE],
                                 libraries=["m"])
    L = ctypes.CDLL(str(path))
    vec = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
    core = ctypes.POINTER(Core)
    d, s, msg, size = c_double, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_size_t
    sig = {
        "ladrc_size": (size, []),
        "ladrc_validate_params": (ctypes.c_int, [d, d, d, d, d, d, s, s, msg, size]),
        "ladrc_validate_B": (ctypes.c_int, [vec, msg, size]),
        "ladrc_configure": (ctypes.c_int, [core, d, d, d, d, d, d, s, s, ctypes.c_int, vec, msg, size]),
        "ladrc_initialize": (ctypes.c_int, [core, vec, vec, vec, vec, vec, vec, vec, msg, size]),
        "ladrc_set_tuning": (None, [core, d, d, d, d, d]),
        "ladrc_retune": (ctypes.c_int, [core, d, d, d, d, d, msg, size]),
        "ladrc_step": (ctypes.c_int, [core, d, d, vec, vec, vec, vec, vec, vec, vec, msg, size]),
        "ladrc_outputs": (None, [core, vec, vec, vec, vec, vec]),
        "ladrc_get_state": (None, [core, vec]),
        "ladrc_set_state": (ctypes.c_int, [core, vec]),
        "ladrc_repr": (ctypes.c_int, [d, msg, size]),
    }
    for name, (res, args) in sig.items():
        f = getattr(L, name)
        f.restype, f.argtypes = res, args
    assert L.ladrc_size() == ctypes.sizeof(Core), "the ctypes mirror of struct ladrc_core is out of date"
    return L


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    """The compiled core."""
    try:
        return load_library(tmp_path_factory.mktemp("ladrc_core"))
    except native.CompilerNotFound as e:
        pytest.skip(f"the C LADRC core is compiled on this machine and there is no C compiler: {e}")


@pytest.fixture(scope="module")
def adapter(tmp_path_factory):
    """The FMU adapter class ``LADRC`` as a plain Python object factory (no FMU build)."""
    saved, before = list(sys.path), set(sys.modules)
    sys.path[:0] = [str(ROOT / "fmus" / "common"), str(ROOT / "fmus" / "controller")]
    try:
        from LADRC import LADRC
    finally:
        sys.path[:] = saved
    res = tmp_path_factory.mktemp("ladrc_resources")
    (res / "pyfmu.cfg").write_text("")  # refusals raise plainly (as under the project's FMI layer)
    yield functools.partial(LADRC, instance_name="reference", resources=str(res))
    for name in ("LADRC", "stewart_slavekit"):  # the FMU tests import these from the FMUs' resources
        if name not in before:
            sys.modules.pop(name, None)


@pytest.fixture(scope="module")
def B_cal():
    return decoupling_matrix(Platform.from_calibration())


def random_B(B_cal, rng):
    """The calibrated B times a random well-conditioned perturbation."""
    P = np.eye(6) + 0.1 * rng.standard_normal((6, 6))
    assert np.linalg.cond(P) < 10
    return B_cal @ P


# ----------------------------------------------------------------------------- wrappers
def raw(**kw):
    """Raw parameter values (LADRCParams field names; h is the FMU's sample_period)."""
    p = dict(omega_o=500.0, omega_c=500.0, xi=1.0, b0=1.0, u_max=50.0, h=H, observer="current", gains="pole-mapped")
    p.update(kw)
    return p


def as_raw(p: LADRCParams):
    return raw(**{k: getattr(p, k) for k in ("omega_o", "omega_c", "xi", "b0", "u_max", "h", "observer", "gains")})


def _str(s):
    return None if s is None else s.encode()


class CLaw:
    """The C core through ctypes; outputs of the last call in ``out`` (rows u, u_cmd, z1, z2, z3)."""

    def __init__(self, lib):
        self.lib = lib
        self.core = Core()
        self.buf = ctypes.create_string_buffer(MSG_SIZE)
        self.out = np.zeros((5, 6))

    @property
    def msg(self) -> str:
        return self.buf.value.decode()

    def _outs(self):
        return [self.out[i] for i in range(5)]

    def configure(self, p, B, active=True) -> int:
        p = as_raw(p) if isinstance(p, LADRCParams) else p
        B = np.ascontiguousarray(B, dtype=float).reshape(36)
        return self.lib.ladrc_configure(ctypes.byref(self.core), p["omega_o"], p["omega_c"], p["xi"], p["b0"],
                                        p["u_max"], p["h"], _str(p["observer"]), _str(p["gains"]), int(active), B,
                                        self.buf, MSG_SIZE)

    def initialize(self, y0, r) -> int:
        return self.lib.ladrc_initialize(ctypes.byref(self.core), np.array(y0, float), np.array(r, float),
                                         *self._outs(), self.buf, MSG_SIZE)

    def step(self, t, y, r, step_size=H) -> int:
        return self.lib.ladrc_step(ctypes.byref(self.core), t, step_size, np.array(y, float), np.array(r, float),
                                   *self._outs(), self.buf, MSG_SIZE)

    def set_tuning(self, **kw):
        self.lib.ladrc_set_tuning(ctypes.byref(self.core), *[kw[k] for k in TUNABLE])

    def retune(self, **kw) -> int:
        return self.lib.ladrc_retune(ctypes.byref(self.core), *[kw[k] for k in TUNABLE], self.buf, MSG_SIZE)

    def get_state(self) -> np.ndarray:
        s = np.zeros(42)
        self.lib.ladrc_get_state(ctypes.byref(self.core), s)
        return s

    def set_state(self, state) -> int:
        return self.lib.ladrc_set_state(ctypes.byref(self.core), np.array(state, float))

    def raw_bytes(self) -> bytes:
        return bytes(memoryview(self.core).cast("B"))

    def restore_bytes(self, data: bytes):
        ctypes.memmove(ctypes.addressof(self.core), data, len(data))


class PyAdapter:
    """The Python FMU adapter driven directly: parameters, inputs, initialization, steps."""

    def __init__(self, make, p, B, active=True):
        p = as_raw(p) if isinstance(p, LADRCParams) else p
        s = self.s = make()
        for k in TUNABLE:
            s.values[s.v[k]] = p[k]
        s.values[s.v["sample_period"]] = p["h"]
        s._other.update(observer=p["observer"], gains=p["gains"], active=bool(active), use_explicit_B=True)
        s.values[s.s_B] = np.asarray(B, float).ravel()

    @property
    def out(self) -> np.ndarray:
        s = self.s
        return s.values[s.s_u.start:s.s_z3.stop].reshape(5, 6)

    def initialize(self, y0, r):
        """None, or the refusal's text (what the FMI layer logs)."""
        s = self.s
        s.values[s.s_y], s.values[s.s_r] = y0, r
        s.enter_initialization_mode()
        try:
            s.update_initial_outputs()
            s.exit_initialization_mode()
        except ParameterError as e:
            return str(e)
        return None

    def step(self, t, y, r, step_size=H):
        """None, or the refusal's text: a refused step's message, or the text of the
        CommunicationStepError a step size that is no multiple of the period raises (fmi2Error)."""
        s = self.s
        s.values[s.s_y], s.values[s.s_r] = y, r
        try:
            return s.step(t, step_size)
        except ValueError as e:
            if type(e).__name__ != "CommunicationStepError":
                raise
            return str(e)

    def set_tuning(self, **kw):
        for k, v in kw.items():
            self.s.set_real([self.s.vr(k)], [v])


def py_outputs(ctrl: MimoLADRC) -> np.ndarray:
    return np.vstack([ctrl.u, ctrl.u_cmd, ctrl.z])


SIGNALS = ("u", "u_cmd", "z1", "z2", "z3")


def rel_errors(got, ref):
    """Per signal, the largest over channels of max|got - ref| / max|ref| (exact match needed where ref is 0)."""
    got, ref = np.asarray(got), np.asarray(ref)  # (steps, 5, 6)
    scale = np.max(np.abs(ref), axis=0)
    diff = np.max(np.abs(got - ref), axis=0)
    rel = np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0), np.where(diff > 0, np.inf, 0.0))
    return {name: float(rel[i].max()) for i, name in enumerate(SIGNALS)}


# ----------------------------------------------------------------------------- scenarios
class SpringPlant:
    """Six decoupled channels xdd = -wn^2 x - 2 zeta wn xd + a, on the zero-order hold of a."""

    def __init__(self, h, wn=60.6, zeta=0.05):
        A = np.zeros((3, 3))
        A[0, 1], A[1, 0], A[1, 1], A[1, 2] = 1.0, -wn * wn, -2.0 * zeta * wn, 1.0
        E = expm(A * h)
        self.Ad, self.Bd = E[:2, :2], E[:2, 2]
        self.x = np.zeros((2, 6))

    def step(self, a):
        self.x = self.Ad @ self.x + np.outer(self.Bd, a)
        return self.x[0].copy()


def measurement(k, amp, phase, rng, noise):
    """A decaying sine per channel plus white noise [m, rad]."""
    t = k * H
    return amp * np.exp(-t / 0.4) * np.sin(2 * np.pi * 35.0 * t + phase) + noise * rng.standard_normal(6)


SCENARIOS = {
    # name: (tuning, closed loop, disturbance scale, retune at step 1000 (None, "pending" through
    # ladrc_set_tuning, "now" through ladrc_retune), the new tuning)
    "open": (dict(omega_o=500.0, omega_c=100.0, u_max=1e4), False, 0.0, None, None),
    "loop": (dict(omega_o=500.0, omega_c=500.0, u_max=50.0), True, 2e3, None, None),
    "loop-saturated": (dict(omega_o=400.0, omega_c=300.0, u_max=10.0), True, 1e4, None, None),
    "loop-retune": (dict(omega_o=500.0, omega_c=100.0, xi=0.7, u_max=50.0), True, 2e3, "pending",
                    dict(omega_o=300.0, omega_c=200.0, xi=1.5, b0=1.3, u_max=20.0)),
    "open-retune-now": (dict(omega_o=700.0, omega_c=150.0, xi=1.5, b0=0.8, u_max=5.0), False, 0.0, "now",
                        dict(omega_o=450.0, omega_c=250.0, xi=0.4, b0=1.1, u_max=3.0)),
}
RUN_CASES = [pytest.param(o, g, s, id=f"{o}-{g}-{s}") for o in OBSERVERS for g in GAINS for s in SCENARIOS]


def run_law(lib, B_cal, rng, p, loop, dist_scale, retune=None, new=None, n=N_STEPS):
    """n steps of MimoLADRC and of the C core on the same measurements.

    Closed loop: the spring plant moves under the force the Python law applies and a
    base-like sine disturbance (``dist_scale`` times 1e-4 m/s2, 1e-3 rad/s2), measured with
    noise; open: a decaying sine plus noise. Also runs a second MimoLADRC whose B^-1 is an
    equally valid inverse (of B^T, transposed) as a yardstick of the trajectory's rounding
    sensitivity. Returns the outputs (n+1, 5, 6) of Python, C and the yardstick, and p_last.
    """
    B = random_B(B_cal, rng)
    ref, alt, c = MimoLADRC(p, B), MimoLADRC(p, B), CLaw(lib)
    alt.B_inv = np.linalg.inv(B.T).T.copy()
    assert c.configure(p, B) == OK, c.msg
    plant = SpringPlant(H)
    amp = np.array([1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3])
    phase = rng.uniform(0, 2 * np.pi, 6)
    r = 1e-5 * rng.standard_normal(6)
    y = 2e-5 * rng.standard_normal(6)
    plant.x[0] = y
    ref.initialize(y, r), alt.initialize(y, r)
    assert c.initialize(y, r) == OK, c.msg
    P, C, A = [py_outputs(ref)], [c.out.copy()], [py_outputs(alt)]
    for k in range(1, n + 1):
        if retune and k == n // 2:
            ref.set_params(p.replace(**new)), alt.set_params(p.replace(**new))
            tuning = {**{f: getattr(p, f) for f in TUNABLE}, **new}
            if retune == "pending":
                c.set_tuning(**tuning)
            else:
                assert c.retune(**tuning) == OK, c.msg
        if loop:
            y = plant.step(B_cal @ ref.u + dist_scale * amp * np.sin(2 * np.pi * 9.0 * k * H + phase)) \
                + 1e-7 * rng.standard_normal(6)
        else:
            y = measurement(k, amp, phase, rng, 1e-6)
        ref.step(y, r), alt.step(y, r)
        assert c.step(k * H, y, r) == OK, f"step {k}: {c.msg}"
        P.append(py_outputs(ref)), C.append(c.out.copy()), A.append(py_outputs(alt))
    np.testing.assert_allclose(c.get_state(), ref.get_state(), rtol=0,
                               atol=1e-12 * np.max(np.abs(ref.get_state())))
    return np.array(P), np.array(C), np.array(A), ref.params


@pytest.mark.parametrize("observer, gains, scenario", RUN_CASES)
def test_law_agrees_with_python(lib, B_cal, rng, observer, gains, scenario):
    """2000 steps of the C core against MimoLADRC: u, u_cmd, z within 1e-12 of each signal's size."""
    tuning, loop, dist, retune, new = SCENARIOS[scenario]
    p = LADRCParams(**{**raw(observer=observer, gains=gains), **tuning})
    P, C, A, p_last = run_law(lib, B_cal, rng, p, loop, dist, retune, new)
    limit = np.where(np.arange(len(P)) >= N_STEPS // 2, p_last.u_max, p.u_max)[:, None]
    saturated = np.mean(np.abs(P[:, 1]) > limit)
    if scenario == "loop-saturated":
        assert saturated > 0.05, f"saturation active in only {saturated:.1%} of the samples"
    if scenario == "open":
        assert saturated == 0.0
    err, yard = rel_errors(C, P), rel_errors(A, P)
    print(f"\n{observer} {gains} {scenario}: saturated {saturated:.1%}; C vs Python " +
          ", ".join(f"{k} {v:.2g}" for k, v in err.items()) + f"; yardstick {max(yard.values()):.2g}")
    assert max(err.values()) <= RTOL, err


@pytest.mark.parametrize("observer, gains", [pytest.param(o, g, id=f"{o}-{g}") for o in OBSERVERS for g in GAINS])
def test_deep_saturation_agrees_to_rounding(lib, B_cal, rng, observer, gains):
    """A force limit far too small (u_max = 2 N, commands up to ~2000 N, the payload drifts by cm).

    Rounding differences then accumulate through the observer's integrating z3 over the 2000
    steps to a few 1e-12 of u_max; Python against Python with another valid B^-1 drifts as
    far (see the printed yardstick). Relative to the command's size, which is what rounds,
    the force still agrees to 1e-12; relative to u_max the bound is 1e-10.
    """
    p = LADRCParams(400.0, 300.0, u_max=2.0, observer=observer, gains=gains)
    P, C, A, _ = run_law(lib, B_cal, rng, p, True, 2e4)
    assert np.mean(np.abs(P[:, 1]) > p.u_max) > 0.9
    err, yard = rel_errors(C, P), rel_errors(A, P)
    u_vs_cmd = np.max(np.abs(C[:, 0] - P[:, 0]), axis=0) / np.max(np.abs(P[:, 1]), axis=0)
    print(f"\n{observer} {gains} deep saturation: C vs Python " + ", ".join(f"{k} {v:.2g}" for k, v in err.items())
          + f"; u vs |u_cmd| {u_vs_cmd.max():.2g}; yardstick {max(yard.values()):.2g}")
    assert max(v for k, v in err.items() if k != "u") <= RTOL, err
    assert u_vs_cmd.max() <= RTOL
    assert err["u"] <= 1e-10


@pytest.mark.parametrize("observer, gains", [pytest.param(o, g, id=f"{o}-{g}") for o in OBSERVERS for g in GAINS])
@pytest.mark.parametrize("xi", [pytest.param(x, id=f"xi{x}") for x in (0.3, 0.7, 1.0, 1.5)])
@pytest.mark.parametrize("omega_o, omega_c", [(500.0, 500.0), (100.0, 2000.0), (3.0, 7.0)])
def test_design_equals_python(lib, B_cal, observer, gains, xi, omega_o, omega_c):
    """Gains (same libm calls, same order) at 4 eps, the step matrix M and B^-1 at rounding."""
    p = LADRCParams(omega_o, omega_c, xi=xi, b0=-1.7, observer=observer, gains=gains)
    d, c = design(p), CLaw(lib)
    assert c.configure(p, B_cal) == OK, c.msg
    got = np.array(list(c.core.d.L) + [c.core.d.kp, c.core.d.kd])
    want = np.array(list(d.L) + [d.kp, d.kd])
    assert np.all(np.abs(got - want) <= 4 * EPS * np.abs(want)), (got, want)
    M_py = MimoLADRC(p, B_cal)._M
    M_c = np.array(c.core.d.M).reshape(4, 6)
    assert np.max(np.abs(M_c - M_py)) <= 8 * EPS * np.max(np.abs(M_py), axis=None)
    Binv_c = np.array(c.core.B_inv).reshape(6, 6)
    Binv_py = np.linalg.inv(B_cal)
    assert np.max(np.abs(Binv_c - Binv_py)) <= 1e-14 * np.max(np.abs(Binv_py))
    assert list(c.core.B) == list(B_cal.ravel()) and c.core.h == H


# ----------------------------------------------------------------------------- the adapter's behaviour
ADAPTER_CASES = [pytest.param(o, g, a, id=f"{o}-{g}-{'active' if a else 'inactive'}")
                 for o in OBSERVERS for g in GAINS for a in (True, False)]


@pytest.mark.parametrize("observer, gains, active", ADAPTER_CASES)
def test_step_sequence_equals_adapter(lib, adapter, B_cal, rng, observer, gains, active):
    """What the FMU publishes, step by step, with refused steps and retunes in between.

    A non-finite input, a bad step size and a bad retune are refused with the adapter's
    message and change nothing (the struct's bytes); the repeated good step then continues
    as if nothing had happened. Inactive: zero forces, z stays [y0, 0, 0], inputs still checked.
    """
    p = raw(observer=observer, gains=gains, omega_o=600.0, omega_c=200.0)
    B = random_B(B_cal, rng)
    py, c = PyAdapter(adapter, p, B, active), CLaw(lib)
    assert c.configure(p, B, active) == OK
    y0, r = 1e-4 * rng.standard_normal(6), 1e-5 * rng.standard_normal(6)
    assert py.initialize(y0, r) is None
    assert c.initialize(y0, r) == OK
    P, C = [py.out.copy()], [c.out.copy()]
    tuning = {k: p[k] for k in TUNABLE}
    refused = 0
    for k in range(1, 401):
        t = (k - 1) * H
        y = measurement(k, 2e-4, 0.3, rng, 1e-6)
        if k == 100:  # bad input
            bad = y.copy()
            bad[4] = math.nan
            before = c.raw_bytes()
            m_py = py.step(t, bad, r)
            assert c.step(t, bad, r) == DISCARD_INPUT and c.msg == m_py and c.raw_bytes() == before
            refused += 1
        if k == 150:  # bad step size
            before = c.raw_bytes()
            m_py = py.step(t, y, r, 1.5 * H)
            assert c.step(t, y, r, 1.5 * H) == ERROR_STEP_SIZE and c.msg == m_py and c.raw_bytes() == before
            refused += 1
        if k == 200:  # a bad retune: refused at the step, pending until fixed
            tuning.update(omega_c=-3.0, xi=0.5)
            py.set_tuning(**tuning), c.set_tuning(**tuning)
            before = c.raw_bytes()
            m_py = py.step(t, y, r)
            assert c.step(t, y, r) == DISCARD_RETUNE and c.msg == m_py and c.raw_bytes() == before
            assert "(tuned at t = " in m_py
            refused += 1
            tuning.update(omega_c=250.0)
            py.set_tuning(**tuning), c.set_tuning(**tuning)
        if k == 300:
            tuning.update(u_max=1.0, b0=0.9)
            py.set_tuning(**tuning), c.set_tuning(**tuning)
        assert py.step(t, y, r) is None
        assert c.step(t, y, r) == OK, c.msg
        P.append(py.out.copy())
        C.append(c.out.copy())
    assert refused == 3
    P, C = np.array(P), np.array(C)
    if active:
        err = rel_errors(C, P)
        assert max(err.values()) <= RTOL, err
        assert np.any(np.abs(P[301:, 1]) > 1.0)  # the retuned u_max saturates
    else:
        assert np.array_equal(C, P)
        assert not C[:, :2].any() and np.all(C[:, 2] == y0) and not C[:, 3:].any()


# ----------------------------------------------------------------------------- refusals
PARAM_CASES = {
    "omega_o-zero": dict(omega_o=0.0),
    "omega_o-negative": dict(omega_o=-1.0),
    "omega_o-nan": dict(omega_o=math.nan),
    "omega_o-tiny-negative": dict(omega_o=-1e-300),
    "omega_c-inf": dict(omega_c=math.inf),
    "omega_c-negative": dict(omega_c=-3.0),
    "xi-zero": dict(xi=0.0),
    "xi-negative": dict(xi=-0.5),
    "b0-zero": dict(b0=0.0),
    "b0-negative-zero": dict(b0=-0.0),
    "b0-nan": dict(b0=math.nan),
    "u_max-negative": dict(u_max=-123456789.123),
    "u_max-minus-inf": dict(u_max=-math.inf),
    "sample_period-zero": dict(h=0.0),
    "sample_period-negative": dict(h=-5e-4),
    "sample_period-inf": dict(h=math.inf),
    "observer-unknown": dict(observer="foo"),
    "observer-case": dict(observer="Current"),
    "observer-quote": dict(observer="it's"),
    "observer-both-quotes": dict(observer="a'b\"c\\d\te"),
    "observer-empty": dict(observer=""),
    "gains-unknown": dict(gains="exact"),
    "first-bad-wins": dict(xi=0.0, omega_o=0.0, gains="x"),
    "parameter-before-B": dict(u_max=0.0, B="singular"),
}


@pytest.mark.parametrize("case", list(PARAM_CASES), ids=list(PARAM_CASES))
def test_parameter_refusal_message(lib, adapter, B_cal, case):
    """ladrc_configure refuses with the adapter's initialization message (the law's, h named sample_period)."""
    kw = dict(PARAM_CASES[case])
    B = np.zeros((6, 6)) if kw.pop("B", None) == "singular" else B_cal
    p = raw(**kw)
    m_py = PyAdapter(adapter, p, B).initialize(np.zeros(6), np.zeros(6))
    c = CLaw(lib)
    assert c.configure(p, B) == BAD_PARAMETER
    assert c.msg == m_py
    assert lib.ladrc_validate_params(p["omega_o"], p["omega_c"], p["xi"], p["b0"], p["u_max"], p["h"],
                                     _str(p["observer"]), _str(p["gains"]), None, 0) == BAD_PARAMETER
    assert c.core.configured == 0  # nothing was set up


def test_valid_edge_parameters_accepted(lib, B_cal):
    """What the Python law accepts the C accepts: negative b0, subnormal bandwidths, huge u_max."""
    for kw in (dict(b0=-2.0), dict(omega_o=5e-324, omega_c=5e-324), dict(u_max=1e308), dict(xi=1e-3, h=1e-9)):
        p = raw(**kw)
        LADRCParams(**p)
        c = CLaw(lib)
        assert c.configure(p, B_cal) == OK, c.msg


def _orthogonal(rng):
    q, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    return q


B_CASES = {
    # name: (matrix maker, message compared exactly (or up to "here it is" for numerical noise))
    "nan-entry": (lambda B, rng: np.where(np.arange(36).reshape(6, 6) == 7, math.nan, B), True),
    "inf-entry": (lambda B, rng: np.where(np.arange(36).reshape(6, 6) == 35, -math.inf, B), True),
    "zero": (lambda B, rng: np.zeros((6, 6)), True),
    "zero-column": (lambda B, rng: B * (np.arange(6) != 2), False),
    "diag-cond-1e13": (lambda B, rng: np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 1e-13]), True),
    "diag-cond-exactly-1e12": (lambda B, rng: np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 1e-12]), True),
    "permuted-diag-cond-2.5e12": (lambda B, rng: np.eye(6)[[3, 1, 5, 0, 2, 4]] * [0.5, 1, 1, 1, 1, 2e-13], True),
    "equal-rows": (lambda B, rng: np.vstack([B[:5], B[4:5]]), False),
    "rank-5-random": (lambda B, rng: _orthogonal(rng) @ np.diag([3, 2, 1, 1, 0.5, 0.0]) @ _orthogonal(rng), False),
}


@pytest.mark.parametrize("case", list(B_CASES), ids=list(B_CASES))
def test_B_refusal_message(lib, adapter, B_cal, rng, case):
    """validate_B's refusals (non-finite, condition number >= 1e12 by the SVD) with its message."""
    make, exact = B_CASES[case]
    B = make(B_cal.copy(), rng)
    with pytest.raises(ParameterError) as e:
        validate_B(B, "B")
    m_py = PyAdapter(adapter, raw(), B).initialize(np.zeros(6), np.zeros(6))
    assert m_py == str(e.value)
    c = CLaw(lib)
    assert c.configure(raw(), B) == BAD_B
    assert lib.ladrc_validate_B(np.ascontiguousarray(B, float).ravel(), None, 0) == BAD_B
    if exact:
        assert c.msg == m_py
    else:  # the condition number of a numerically singular matrix is rounding noise (> 1e15 in both)
        head = m_py.split("here it is ")[0]
        assert c.msg.startswith(head)
        assert float(c.msg.split("here it is ")[1]) > 1e15 and float(m_py.split("here it is ")[1]) > 1e15


@pytest.mark.parametrize("target", [pytest.param(x, id=f"cond-{x:.0e}") for x in (1e3, 1e8, 3e11, 3e12, 1e14)])
def test_B_condition_decided_as_numpy(lib, rng, target):
    """Random matrices of a given condition number: the same decision as numpy's SVD, the same
    message up to the reported condition number, and that number within the accuracy with which
    any SVD resolves sigma_min (about eps * cond relative)."""
    for _ in range(5):
        s = np.geomspace(1.0, 1.0 / target, 6) * 10.0 ** rng.uniform(-3, 3)
        B = _orthogonal(rng) @ np.diag(s) @ _orthogonal(rng)
        sv = np.linalg.svd(B, compute_uv=False)
        buf = ctypes.create_string_buffer(MSG_SIZE)
        rc = lib.ladrc_validate_B(B.ravel().copy(), buf, MSG_SIZE)
        assert (rc == OK) == bool(sv[-1] > sv[0] / 1e12)
        if rc != OK:
            with pytest.raises(ParameterError) as e:
                validate_B(B)
            head, cond_py = str(e.value).split("here it is ")
            head_c, cond_c = buf.value.decode().split("here it is ")
            assert head_c == head
            assert abs(float(cond_c) / float(cond_py) - 1) <= 5e-3 + 100 * EPS * target


@pytest.mark.parametrize("scale", [1e-200, 1e200])
def test_B_scaled_far_from_one_accepted(lib, B_cal, scale):
    B = B_cal * scale
    validate_B(B)
    assert lib.ladrc_validate_B(B.ravel().copy(), None, 0) == OK


INIT_CASES = {
    "pose-nan": ({2: math.nan}, {}),
    "pose-inf-first-of-two": ({1: -math.inf, 4: math.nan}, {}),
    "reference-inf": ({}, {6: math.inf}),
    "pose-before-reference": ({3: math.nan}, {1: math.nan}),
}


@pytest.mark.parametrize("case", list(INIT_CASES), ids=list(INIT_CASES))
def test_initial_input_refusal_message(lib, adapter, B_cal, case):
    bad_y, bad_r = INIT_CASES[case]
    y0, r = np.full(6, 1e-4), np.zeros(6)
    for i, v in bad_y.items():
        y0[i - 1] = v
    for i, v in bad_r.items():
        r[i - 1] = v
    m_py = PyAdapter(adapter, raw(), B_cal).initialize(y0, r)
    c = CLaw(lib)
    assert c.configure(raw(), B_cal) == OK
    assert c.initialize(y0, r) == BAD_INITIAL_INPUT
    assert c.msg == m_py and c.core.initialized == 0


STEP_CASES = {
    "step-size-one-and-a-half": dict(t=0.0015, step_size=7.5e-4),
    "step-size-tiny-off": dict(t=0.0, step_size=5e-4 * (1 + 2e-9)),
    "step-size-t-large": dict(t=12345.678912, step_size=2.5e-4),
    "step-size-t-small": dict(t=1e-5, step_size=1.00025),
    "step-size-t-1e6": dict(t=1234567.0, step_size=1e-4),
    "input-pose-nan": dict(t=0.0015, y={2: math.nan}),
    "input-pose-inf": dict(t=0.25, y={6: math.inf}),
    "input-reference-minus-inf": dict(t=1.0, r={1: -math.inf}),
    "input-pose-before-reference": dict(t=0.1, y={5: math.nan}, r={1: math.nan}),
    "step-size-before-input": dict(t=0.1, y={5: math.nan}, step_size=7.5e-4),
    "input-before-retune": dict(t=0.1, y={1: math.nan}, tune=dict(omega_o=0.0)),
    **{f"retune-{k}": dict(t=0.0025, tune={k: v}) for k, v in
       (("omega_o", 0.0), ("omega_c", -3.0), ("xi", math.nan), ("b0", 0.0), ("u_max", -math.inf))},
    "retune-first-bad-wins": dict(t=0.0025, tune=dict(u_max=0.0, xi=-1.0)),
}


@pytest.mark.parametrize("case", list(STEP_CASES), ids=list(STEP_CASES))
def test_step_refusal_message(lib, adapter, B_cal, case):
    """A refused step: the adapter's message, the struct unchanged, the repeated step as the first would be."""
    kw = STEP_CASES[case]
    y, r = np.full(6, 1e-4), np.zeros(6)
    for i, v in kw.get("y", {}).items():
        y[i - 1] = v
    for i, v in kw.get("r", {}).items():
        r[i - 1] = v
    py, c, twin = PyAdapter(adapter, raw(), B_cal), CLaw(lib), CLaw(lib)
    assert py.initialize(np.zeros(6), np.zeros(6)) is None
    for x in (c, twin):
        assert x.configure(raw(), B_cal) == OK and x.initialize(np.zeros(6), np.zeros(6)) == OK
    if "tune" in kw:
        tuning = {**{k: raw()[k] for k in TUNABLE}, **kw["tune"]}
        py.set_tuning(**tuning)
        c.set_tuning(**tuning)
    before = c.raw_bytes()
    m_py = py.step(kw["t"], y, r, kw.get("step_size", H))
    assert m_py is not None
    rc = c.step(kw["t"], y, r, kw.get("step_size", H))
    assert rc in (ERROR_STEP_SIZE, DISCARD_INPUT, DISCARD_RETUNE)
    assert c.msg == m_py
    assert c.raw_bytes() == before
    assert not c.out.any()  # nothing written
    if "tune" not in kw:  # fixed input and step: what the first attempt would have given
        good = np.full(6, 1e-4)
        assert c.step(kw["t"], good, np.zeros(6)) == OK and twin.step(kw["t"], good, np.zeros(6)) == OK
        assert np.array_equal(c.out, twin.out)


DIVERGE_CASES = {
    "euler-unstable": ("euler", dict(omega_o=5000.0), None),  # w_o h = 2.5: observer pole at -1.5
    **{f"{o}-overflow": (o, {}, 1e306) for o in OBSERVERS},  # a huge finite measurement overflows z
}


@pytest.mark.parametrize("case", list(DIVERGE_CASES), ids=list(DIVERGE_CASES))
def test_divergence_refused(lib, adapter, B_cal, rng, case):
    """The observer state no longer finite (with finite inputs): refused with the adapter's
    message and nothing changes, in C and in the numpy adapter (its law's state and outputs as
    before the step, so the same step is refused again). Both check z, u and the unsaturated
    command entry by entry, so they refuse at the same step."""
    observer, kw, big = DIVERGE_CASES[case]
    p = raw(observer=observer, **kw)
    py, c = PyAdapter(adapter, p, B_cal), CLaw(lib)
    assert py.initialize(np.zeros(6), np.zeros(6)) is None
    assert c.configure(p, B_cal) == OK and c.initialize(np.zeros(6), np.zeros(6)) == OK
    k_c = k_py = m_c = m_py = None
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(5000):
            y = 1e-4 * rng.standard_normal(6)
            if big is not None and k in (10, 11):
                y[2] = big
            if k_c is None:
                before = c.raw_bytes()
                if c.step(k * H, y, np.zeros(6)) != OK:
                    k_c, m_c = k, c.msg
                    assert c.raw_bytes() == before
                    assert c.step(k * H, y, np.zeros(6)) == DISCARD_DIVERGED  # and again, the same
            if k_py is None:
                state, out = py.s._ctrl.get_state(), py.out.copy()
                m = py.step(k * H, y, np.zeros(6))
                if m is not None:
                    k_py, m_py = k, m
                    # nothing changed (the state is finite still), and the same step is refused again
                    assert np.array_equal(py.s._ctrl.get_state(), state) and np.isfinite(state).all()
                    assert np.array_equal(py.out, out)
                    assert py.step(k * H, y, np.zeros(6)) == m
            if k_c is not None and k_py is not None:
                break
    assert k_py is not None, "the Python adapter did not diverge"
    assert k_c is not None and k_c == k_py
    assert m_c == f"the controller state is not finite after the step from t = {k_c * H:.6g} s (the loop is " \
                  "unstable: check omega_o, omega_c, the observer form and the model B)"
    assert m_py == m_c.replace(f"{k_c * H:.6g}", f"{k_py * H:.6g}")
    print(f"\n{case}: refused at step {k_c} (C) and {k_py} (Python)")


def test_nan_step_size_refused(lib, adapter, B_cal):
    """A NaN communication step is refused by both, with the same message, and changes nothing."""
    py, c = PyAdapter(adapter, raw(), B_cal), CLaw(lib)
    assert py.initialize(np.zeros(6), np.zeros(6)) is None
    assert c.configure(raw(), B_cal) == OK and c.initialize(np.zeros(6), np.zeros(6)) == OK
    before = py.s._ctrl.get_state()
    m_py = py.step(0.0, np.zeros(6), np.zeros(6), math.nan)
    assert c.step(0.0, np.zeros(6), np.zeros(6), math.nan) == ERROR_STEP_SIZE
    assert c.msg.startswith("communication step nan s at t = 0 s is not a whole multiple of the controller's sample "
                            "period")
    assert m_py == c.msg
    assert py.s._ctrl.get_state() == before


def test_messages_independent_of_locale(lib, B_cal, decimal_comma_locale):
    """A C locale with a decimal comma (set by a host) changes nothing in the messages."""
    import locale

    old = locale.setlocale(locale.LC_NUMERIC)
    locale.setlocale(locale.LC_NUMERIC, decimal_comma_locale)
    try:
        assert locale.localeconv()["decimal_point"] == ","
        assert [_repr_c(lib, x) for x in (0.5, 1e-5, 123.456, 2.0 ** -1022)] == \
            [repr(x) for x in (0.5, 1e-5, 123.456, 2.0 ** -1022)]
        c = CLaw(lib)
        assert c.configure(raw(), B_cal) == OK and c.initialize(np.zeros(6), np.zeros(6)) == OK
        assert c.step(0.0015, np.zeros(6), np.zeros(6), 7.5e-4) == ERROR_STEP_SIZE
        assert c.msg.startswith("communication step 0.00075 s at t = 0.0015 s is not a whole multiple")
    finally:
        locale.setlocale(locale.LC_NUMERIC, old)


def test_not_ready(lib, B_cal):
    c = CLaw(lib)
    assert c.step(0.0, np.zeros(6), np.zeros(6)) == NOT_READY
    assert c.msg == "ladrc_step called before ladrc_configure"
    assert c.initialize(np.zeros(6), np.zeros(6)) == NOT_READY
    assert c.configure(raw(), B_cal) == OK
    assert c.step(0.0, np.zeros(6), np.zeros(6)) == NOT_READY
    assert c.msg == "ladrc_step called before ladrc_initialize (or ladrc_set_state)"


def test_message_truncated_safely(lib):
    """A small buffer gets a NUL-terminated prefix of the message."""
    B = np.full(36, math.nan)
    full = ctypes.create_string_buffer(MSG_SIZE)
    assert lib.ladrc_validate_B(B, full, MSG_SIZE) == BAD_B
    for n in (1, 2, 17, 100):
        buf = ctypes.create_string_buffer(b"\xff" * (n + 8))
        assert lib.ladrc_validate_B(B, buf, n) == BAD_B
        assert buf.raw[n - 1] == 0 and buf.raw[n:n + 8] == b"\xff" * 8
        assert buf.value.decode() == full.value.decode()[:n - 1]
    assert len(full.value) < MSG_SIZE - 1


# ----------------------------------------------------------------------------- state
@pytest.mark.parametrize("observer", OBSERVERS)
def test_state_copy_and_python_state(lib, B_cal, rng, observer):
    """memcpy of the struct restores bit-exactly; a MimoLADRC.get_state loads into the C and runs on equal."""
    p = LADRCParams(500.0, 200.0, observer=observer, u_max=5.0)
    B = random_B(B_cal, rng)
    c, ref = CLaw(lib), MimoLADRC(p, B)
    assert c.configure(p, B) == OK and c.initialize(np.zeros(6), np.zeros(6)) == OK
    ref.initialize(np.zeros(6), np.zeros(6))
    ys = [measurement(k, 3e-4, 1.0, rng, 1e-6) for k in range(80)]
    for k in range(20):
        c.step(k * H, ys[k], np.zeros(6))
        ref.step(ys[k], np.zeros(6))
    saved = c.raw_bytes()
    c.set_tuning(omega_o=300.0, omega_c=100.0, xi=1.0, b0=1.0, u_max=5.0)  # pending, saved without it
    first = []
    for k in range(20, 40):
        assert c.step(k * H, ys[k], np.zeros(6)) == OK
        first.append(c.out.copy())
    c.restore_bytes(saved)
    assert c.core.has_pending == 0
    outs = [np.zeros(6) for _ in range(5)]
    lib.ladrc_outputs(ctypes.byref(c.core), *outs)  # what the FMU publishes after a restore
    assert np.array_equal(np.vstack(outs[:2]), [c.core.u, c.core.u_cmd])
    assert np.array_equal(np.vstack(outs[2:]), np.array(c.core.z).reshape(3, 6))
    again = []
    for k in range(20, 40):
        assert c.step(k * H, ys[k], np.zeros(6)) == OK
        again.append(c.out.copy())
    assert not np.array_equal(first, again)  # the pending retune was not in the saved state
    copy = CLaw(lib)
    copy.restore_bytes(saved)  # into another instance
    twin = []
    for k in range(20, 40):
        assert copy.step(k * H, ys[k], np.zeros(6)) == OK
        twin.append(copy.out.copy())
    assert np.array_equal(again, twin)
    # the Python law's state, loaded into the C, continues as the Python does
    fresh = CLaw(lib)
    assert fresh.configure(p, B) == OK
    assert fresh.set_state(ref.get_state()) == OK
    out_c, out_py = [], []
    for k in range(20, 80):
        assert fresh.step(k * H, ys[k], np.zeros(6)) == OK
        ref.step(ys[k], np.zeros(6))
        out_c.append(fresh.out.copy())
        out_py.append(py_outputs(ref))
    err = rel_errors(out_c, out_py)
    assert max(err.values()) <= RTOL, err


# ----------------------------------------------------------------------------- number formatting
def _repr_c(lib, x):
    buf = ctypes.create_string_buffer(64)
    n = lib.ladrc_repr(x, buf, 64)
    assert n == len(buf.value)
    return buf.value.decode()


def test_repr_equals_python(lib, rng):
    """Python's repr of a float, for special values, decades and random bit patterns."""
    special = [0.0, -0.0, 1.0, -1.0, 0.1, 0.5, 5e-4, 1e-4, 1e-5, 1.5e-5, 0.00012345, 123.456, 1e15, 1e16, 1e17,
               9999999999999998.0, 1234567890123456.7, 12345678901234567890.0, 2.0 ** 53, 5e-324, -5e-324,
               2.2250738585072014e-308, 1.7976931348623157e308, math.pi, -math.e, 1 / 3, 2 / 3, 500.0, 1e12, 1e-12,
               4.35e-6, 0.30000000000000004, math.nan, math.inf, -math.inf]
    decades = [s * 10.0 ** e for e in range(-30, 31) for s in (1.0, -1.0, 1.25, 9.999999999999999)]
    # powers of two (where the interval that rounds to x is lopsided) and of ten, and their neighbours
    edges = [math.ldexp(1.0, e) for e in range(-1074, 1024)] + [float(f"1e{e}") for e in range(-323, 309)]
    edges += [float(np.nextafter(v, w)) for v in edges for w in (0.0, math.inf)]
    bits = rng.integers(0, 2 ** 63, 20000, dtype=np.uint64) | (rng.integers(0, 2, 20000, dtype=np.uint64) << 63)
    randoms = [float(x) for x in bits.view(np.float64) if np.isfinite(x)]
    uniform = list(rng.uniform(-1e3, 1e3, 5000)) + list(rng.standard_normal(5000) * 1e-4)
    bad = [(x, _repr_c(lib, x), repr(x)) for x in special + decades + edges + randoms + uniform
           if _repr_c(lib, x) != repr(float(x))]
    assert not bad, bad[:10]


@pytest.mark.parametrize("t", [0.0, -0.0, 0.0015, 1e-5, 1.5e-5, 0.0001, 2.5, 123456.4, 999999.5, 1234567.0,
                               0.1 + 0.2, 1e300, -7.25e-9, math.nan, math.inf])
def test_time_format_equals_python(lib, adapter, B_cal, t):
    """Times are printed as Python's format(t, '.6g') (here in the step-size refusal)."""
    py, c = PyAdapter(adapter, raw(), B_cal), CLaw(lib)
    assert py.initialize(np.zeros(6), np.zeros(6)) is None
    assert c.configure(raw(), B_cal) == OK and c.initialize(np.zeros(6), np.zeros(6)) == OK
    m_py = py.step(t, np.zeros(6), np.zeros(6), 7.5e-4)
    assert c.step(t, np.zeros(6), np.zeros(6), 7.5e-4) == ERROR_STEP_SIZE
    assert c.msg == m_py


# ----------------------------------------------------------------------------- the adapter on the C law
@pytest.fixture(scope="module")
def compiled_adapter(adapter, tmp_path_factory):
    """The FMU adapter with the compiled law in its resources, as the build packs it
    (``stewart_cosim.build.compile_ladrc_core``: ladrc_core.c, plant_core.c and the generated dynamics)."""
    from stewart_cosim.build import compile_ladrc_core

    try:
        so = compile_ladrc_core(tmp_path_factory.mktemp("ladrc_core_lib"))
    except (native.CompilerNotFound, ImportError) as e:
        pytest.skip(f"the compiled law needs a C compiler and CasADi: {e}")
    res = tmp_path_factory.mktemp("ladrc_resources_compiled")
    (res / "pyfmu.cfg").write_text("")
    (res / "stewart_ladrc_core.so").write_bytes(so.read_bytes())
    return functools.partial(adapter.func, instance_name="compiled", resources=str(res))


@pytest.mark.parametrize("observer, gains, active", ADAPTER_CASES)
def test_the_adapter_on_the_compiled_law_is_the_c_core(lib, compiled_adapter, adapter, B_cal, rng, observer, gains,
                                                       active):
    """The adapter with the compiled law in its resources publishes the C core's doubles, step for step,
    and refuses with its messages; against the numpy adapter it holds the law's 1e-12."""
    from stewart_ladrc.core import CompiledLADRC

    p = raw(observer=observer, gains=gains, omega_o=600.0, omega_c=200.0)
    B = random_B(B_cal, rng)
    comp, ref, c = PyAdapter(compiled_adapter, p, B, active), PyAdapter(adapter, p, B, active), CLaw(lib)
    assert c.configure(p, B, active) == OK
    y0, r = 1e-4 * rng.standard_normal(6), 1e-5 * rng.standard_normal(6)
    assert comp.initialize(y0, r) is None and ref.initialize(y0, r) is None and c.initialize(y0, r) == OK
    assert isinstance(comp.s._ctrl, CompiledLADRC) and isinstance(ref.s._ctrl, MimoLADRC)
    out, numpy_out = [comp.out.copy()], [ref.out.copy()]
    assert np.array_equal(comp.out, c.out)
    tuning = {k: p[k] for k in TUNABLE}
    for k in range(1, 401):
        t = (k - 1) * H
        y = measurement(k, 2e-4, 0.3, rng, 1e-6)
        bad = y.copy()
        bad[2] = math.inf
        if k == 100:
            before = comp.out.copy()
            m = comp.step(t, bad, r)
            assert c.step(t, bad, r) == DISCARD_INPUT and m == c.msg and np.array_equal(comp.out, before)
        if k == 150:
            for h in (1.5 * H, math.nan):
                m = comp.step(t, y, r, h)
                assert c.step(t, y, r, h) == ERROR_STEP_SIZE and m == c.msg
        if k == 200:
            tuning.update(omega_o=-1.0)
            for s in (comp, ref):
                s.set_tuning(**tuning)
            c.set_tuning(**tuning)
            m = comp.step(t, y, r)
            assert c.step(t, y, r) == DISCARD_RETUNE and m == c.msg == ref.step(t, y, r)
            tuning.update(omega_o=700.0)
            for s in (comp, ref):
                s.set_tuning(**tuning)
            c.set_tuning(**tuning)
        assert comp.step(t, y, r) is None and ref.step(t, y, r) is None
        assert c.step(t, y, r) == OK, c.msg
        assert np.array_equal(comp.out, c.out), f"step {k}: the adapter's outputs are not the C core's"
        out.append(comp.out.copy())
        numpy_out.append(ref.out.copy())
    err = rel_errors(np.array(out), np.array(numpy_out))
    assert max(err.values()) <= RTOL, err


def test_the_adapter_takes_B_from_the_plant_core(compiled_adapter, adapter):
    """Without an explicit B the compiled adapter builds B = M^-1 H_p in C (no LAPACK): numpy's
    ``decoupling_matrix`` to 1e-13 of its largest entry, and the same doubles in every instance."""
    made = []
    for make in (compiled_adapter, adapter, compiled_adapter):
        s = make()
        s._other.update(use_explicit_B=False)
        made.append(np.array(s._B(), dtype=float))
    compiled, reference, again = made
    assert np.array_equal(compiled, again)
    assert np.abs(compiled - reference).max() <= 1e-13 * np.abs(reference).max()
    assert not np.array_equal(compiled, np.zeros((6, 6)))


# ----------------------------------------------------------------------------- steps of several samples
@pytest.mark.parametrize("observer", OBSERVERS)
def test_a_step_of_n_periods_is_n_samples_with_the_inputs_held(lib, adapter, B_cal, rng, observer):
    """A communication step of 3 periods: in C, bit for bit three steps of one period with the same
    inputs; in the numpy adapter, bit for bit its own three steps, and the C law's to 1e-12."""
    p = raw(observer=observer, omega_o=600.0, omega_c=200.0)
    B = random_B(B_cal, rng)
    c3, c1 = CLaw(lib), CLaw(lib)
    py3, py1 = PyAdapter(adapter, p, B), PyAdapter(adapter, p, B)
    for x in (c3, c1):
        assert x.configure(p, B) == OK and x.initialize(np.zeros(6), np.zeros(6)) == OK
    assert py3.initialize(np.zeros(6), np.zeros(6)) is None and py1.initialize(np.zeros(6), np.zeros(6)) is None
    C3, P3 = [], []
    for k in range(100):
        y, r = measurement(k, 2e-4, 0.3, rng, 1e-6), 1e-5 * np.ones(6)
        t = 3 * k * H
        assert c3.step(t, y, r, 3 * H) == OK, c3.msg
        assert py3.step(t, y, r, 3 * H) is None
        for j in range(3):
            assert c1.step(t + j * H, y, r) == OK and py1.step(t + j * H, y, r) is None
        assert np.array_equal(c3.out, c1.out) and np.array_equal(py3.out, py1.out)
        C3.append(c3.out.copy())
        P3.append(py3.out.copy())
    err = rel_errors(np.array(C3), np.array(P3))
    assert max(err.values()) <= RTOL, err


def test_a_refusal_in_a_later_sample_changes_nothing(lib, adapter, B_cal):
    """A loop that diverges within a step of many periods: the step is refused (with the time of the
    sample that diverged) and the controller, C and numpy, is as before it."""
    p = raw(observer="euler", omega_o=5000.0)  # w_o h = 2.5: an unstable observer pole at -1.5
    B = B_cal
    c, py = CLaw(lib), PyAdapter(adapter, p, B)
    assert c.configure(p, B) == OK and c.initialize(np.zeros(6), np.zeros(6)) == OK
    assert py.initialize(np.zeros(6), np.zeros(6)) is None
    y = np.full(6, 1e-3)
    before_c, before_py = c.raw_bytes(), py.s._ctrl.get_state()
    with np.errstate(over="ignore", invalid="ignore"):
        rc = c.step(0.0, y, np.zeros(6), 5000 * H)
        m_py = py.step(0.0, y, np.zeros(6), 5000 * H)
    assert rc == DISCARD_DIVERGED and c.raw_bytes() == before_c
    assert m_py == c.msg and py.s._ctrl.get_state() == before_py
    t_bad = float(re.search(r"after the step from t = (\S+) s", c.msg).group(1))
    assert t_bad > 0  # a later sample than the first
