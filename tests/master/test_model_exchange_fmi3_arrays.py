"""FMI 3.0 model exchange with an array state (cosim.fmi.fmi3_me over the flat view of cosim.fmi.fmi3),
on tests/master/me_fmu/decay3.c: der(x) = A x + b u with x of dimension n = 3 (a structural parameter),
A a 3 x 3 parameter array (decay plus rotation, every element driving the others), b and x0 arrays of
dimension n; its model description is hand-written in build_decay3.py.

The reference is the closed form for an input held at u: with M = [[A, b], [0, 0]],
[x(t); u] = expm(M t) [x0; u] (scipy.linalg.expm). Stated tolerances, on the largest error of any
element at any communication point over 2 s:

- fixed-step (RK4, 4 substeps of 2.5 ms): the bound :func:`rk4_bound`, 1.4e-10 here (measured 1.7e-11).
  RK4 applied to z' = M z is the map T4(dt M), whose local error is sum_{k>=5} (dt M)^k / k!, at most
  (dt |M|)^5 / 120 * exp(dt |M|) * |z| in the 2-norm. The error in u is zero, and the one in x is
  propagated by T4(dt A), which lies within (dt |A|)^5 / 120 * exp(dt |A|) of expm(dt A), whose norm
  is at most exp(-0.3 dt) (A + A^T = 2 diag(-0.3, -0.6, -1)): a contraction, so the global error is at
  most the sum of the local ones. Halving dt divides the error by 16 (measured 15.7).
- CVODE (rtol 1e-10, absolute 1e-10 with nominals 1): 1e-7. CVODE bounds each step's local error,
  not the global one; over 2 s this system accumulates a few 1e-9 (measured 3.9e-9).

fmpy.simulate_fmu (CVode, rtol 1e-10) agrees with the master within the CVODE band: measured 3.9e-9
against the fixed-step solver, 3e-16 against the master's CVODE (the same SUNDIALS through fmpy.sundials).

A swap of two elements would move the result by at least 0.3 (see
``test_the_closed_form_tells_every_pair_of_elements_apart``), far outside both bands.
"""
from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

import cosim
from cosim import ssp as S
from cosim.fmi.fmi3_me import FMI3ModelExchangeInstance

sys.path.insert(0, str(Path(__file__).parent / "me_fmu"))
from build_decay3 import A, B, X0, build_decay3  # noqa: E402
from cosim_testkit import make_system, write_package  # noqa: E402

pytestmark = pytest.mark.fmu

STEP, STOP = 0.01, 2.0
U = 0.8  #: the input, held over the run
X0_2 = 0.75  #: the start value the SSD gives x0[2] (the FMU's default is 0)
X = [f"decay.x[{i}]" for i in (1, 2, 3)]
SETTINGS = {"fixed-step": {"solver": "fixed-step", "substeps": 4}, "cvode": {"solver": "cvode", "rtol": 1e-10}}
CVODE_TOL = 1e-7


#: the system matrix of [x; u] for an input held: d/dt [x; u] = M [x; u]
M = np.block([[A, B[:, None]], [np.zeros((1, 4))]])
#: the initial state: the FMU's x0 with the SSD's x0[2]
X0_SSD = np.array([X0[0], X0_2, X0[2]])
FINE = np.linspace(0.0, STOP, 801)  #: the fixed-step solver's substep times (4 per communication step)


def closed_form(t, x0=X0_SSD, u=U) -> np.ndarray:
    """x at the times ``t`` (rows) for the input held at ``u``: the first three rows of expm(M t) [x0; u]."""
    return np.array([(expm(M * tk) @ np.r_[x0, u])[:3] for tk in np.atleast_1d(t)])


def rk4_bound(substeps: int, z_max: float) -> float:
    """The bound on RK4's global error over [0, STOP] in the 2-norm (see the module docstring), for a run
    whose exact [x; u] stays within ``z_max`` in the 2-norm."""
    r = STEP / substeps * np.linalg.norm(M, 2)
    return round(STOP / STEP) * substeps * r ** 5 / 120 * np.exp(r) * z_max


def largest_norm(x: np.ndarray, u) -> float:
    """The largest 2-norm of [x; u] over the rows of ``x`` (``u`` one per row, or one for all)."""
    return float(np.sqrt((x ** 2).sum(axis=1) + np.broadcast_to(u, len(x)) ** 2).max())


def rk4_tol() -> float:
    """The fixed-step tolerance of a run from the SSD's start with u = U."""
    return rk4_bound(4, largest_norm(closed_form(FINE), U))


@pytest.fixture(scope="module")
def decay(tmp_path_factory):
    from fmpy.validation import validate_fmu

    fmu = build_decay3(tmp_path_factory.mktemp("decay3"))
    assert validate_fmu(str(fmu)) == []
    return fmu


def _flat_connectors(fmu):
    """The FMU's connectors as the master's SSDs name an FMI 3.0 array's elements (``x[1]``, ``A[2,3]``)."""
    from fmpy import read_model_description

    from cosim.fmi.fmi3 import flat_model_description

    md = flat_model_description("decay", read_model_description(str(fmu)))
    return [S.Connector(v.name, v.causality, v.type) for v in md.modelVariables
            if v.causality in ("input", "output", "parameter")]


def _ssp(tmp_path, decay, others=None, connections=(), starts=None, **kw):
    """A package with the FMU as component ``decay`` (x0[2] and u bound in the SSD) and ``others``."""
    starts = {"x0[2]": X0_2, "u": U} if starts is None else starts
    ps = S.ParameterSet("start", [S.Parameter(k, "Real", v) for k, v in starts.items()])
    fmus = {"decay": decay, **(others or {})}
    structure = make_system(fmus, connections, bindings={"decay": [S.ParameterBinding(parameter_set=ps)]},
                            step_size=STEP, **kw)
    comp = next(c for c in structure.system.components if c.name == "decay")
    comp.connectors = _flat_connectors(decay)
    return write_package(tmp_path / "system", structure, fmus)


def _run(path, settings, **kw):
    with cosim.Simulation(path, stop_time=STOP, model_exchange={"decay": settings}, **kw) as sim:
        res = sim.run().copy()
        return res, sim._instances[0]


def _states(res) -> np.ndarray:
    return np.stack([res[n] for n in X], axis=1)


def test_the_master_names_the_elements_and_the_ssd_start_of_x0_2_starts_the_state(tmp_path, decay):
    with cosim.Simulation(_ssp(tmp_path, decay), stop_time=STOP) as sim:
        md = sim.model_descriptions["decay"]
        names = [v.name for v in md.modelVariables]
        assert [n for n in names if n.startswith("x[")] == ["x[1]", "x[2]", "x[3]"]
        assert [n for n in names if n.startswith("A[")] == [f"A[{i},{j}]" for i in (1, 2, 3) for j in (1, 2, 3)]
        assert "n" not in names  # the dimension, a structural parameter, is not exposed
        assert [d.variable.name for d in md.derivatives] == ["der(x)[1]", "der(x)[2]", "der(x)[3]"]
        assert {v.variable.name: v.shape for v in md.fmi3_variables if v.shape} == \
            {"x": (3,), "der(x)": (3,), "x0": (3,), "A": (3, 3), "b": (3,)}
        sim.initialize()
        inst = sim._instances[0]
        assert type(inst) is FMI3ModelExchangeInstance and inst.nx == 3 and inst.nz == 0
        assert sim.get_value("decay.x0[2]") == X0_2 and sim.get_value("decay.x[2]") == X0_2
        assert [sim.get_value(f"decay.A[{i},{j}]") for i in (1, 2, 3) for j in (1, 2, 3)] == list(A.ravel())
        res = sim.run()
    np.testing.assert_array_equal(_states(res)[0], X0_SSD)
    assert res["decay.y"][0] == pytest.approx(X0_SSD.sum(), abs=1e-15)


@pytest.mark.parametrize("solver", list(SETTINGS), ids=list(SETTINGS))
def test_the_states_follow_the_closed_form(tmp_path, decay, solver):
    res, inst = _run(_ssp(tmp_path, decay), SETTINGS[solver])
    assert inst.settings.solver == solver
    t = res["time"]
    np.testing.assert_allclose(t, np.arange(round(STOP / STEP) + 1) * STEP, rtol=0, atol=1e-12)
    exact = closed_form(t)
    tol = rk4_tol() if solver == "fixed-step" else CVODE_TOL
    for i, name in enumerate(X):
        err = np.abs(res[name] - exact[:, i]).max()
        assert err <= tol, f"{name}: {err:.3g} > {tol:.3g}"
    assert np.abs(res["decay.y"] - exact.sum(axis=1)).max() <= 3 * tol  # y = x[1] + x[2] + x[3]


def test_the_closed_form_tells_every_pair_of_elements_apart():
    """Swapping two elements (in the FMU, the flat view or the recording) moves them far outside the bands."""
    x = closed_form(np.linspace(0.0, STOP, 201))
    for i, j in itertools.combinations(range(3), 2):
        assert np.abs(x[:, i] - x[:, j]).max() > 0.3, (i, j)


@pytest.mark.parametrize("solver,coarse,fine,ratio", [
    ("fixed-step", {"substeps": 2}, {"substeps": 4}, (12.0, 20.0)),  # 4th order: 2^4 = 16
    ("cvode", {"rtol": 1e-8}, {"rtol": 1e-10}, (10.0, np.inf)),
], ids=["fixed-step", "cvode"])
def test_the_error_shrinks_as_the_solver_is_tightened(tmp_path, decay, solver, coarse, fine, ratio):
    """The solvers converge to the closed form on the array state (a state paired with another's
    derivative would converge to something else, or not at all)."""
    path = _ssp(tmp_path, decay)
    errors = []
    for extra in (coarse, fine):
        res, _ = _run(path, {"solver": solver, **extra})
        errors.append(np.abs(_states(res) - closed_form(res["time"])).max())
    assert ratio[0] < errors[0] / errors[1] < ratio[1], errors


def test_fmpy_simulates_the_fmu_and_agrees_with_the_master(tmp_path, decay):
    from fmpy import simulate_fmu

    ref = simulate_fmu(str(decay), stop_time=STOP, output_interval=STEP, relative_tolerance=1e-10,
                       start_values={"u": U, "x0": list(X0_SSD)}, output=["x", "y"])
    assert ref["x"].shape == (round(STOP / STEP) + 1, 3)
    np.testing.assert_allclose(ref["x"], closed_form(ref["time"]), rtol=0, atol=CVODE_TOL)
    path = _ssp(tmp_path, decay)
    for solver in SETTINGS:
        res, _ = _run(path, SETTINGS[solver])
        np.testing.assert_allclose(res["time"], ref["time"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(_states(res), ref["x"], rtol=0, atol=CVODE_TOL, err_msg=solver)
        np.testing.assert_allclose(res["decay.y"], ref["y"], rtol=0, atol=3 * CVODE_TOL, err_msg=solver)


def test_a_constant_input_from_another_fmu_and_an_element_wired_out(tmp_path, decay, fmus):
    """``source.y`` (a gain with bias U and no input: y = U) feeds ``decay.u``; ``decay.x[3]`` feeds
    ``probe.u`` (k = 1, bias 0), which samples it: under Jacobi, probe.y(t_k+1) = x[3](t_k)."""
    path = _ssp(tmp_path, decay, {"source": fmus["gain"], "probe": fmus["gain"]},
                [("source.y", "decay.u"), ("decay.x[3]", "probe.u")], starts={"x0[2]": X0_2}, scheme="jacobi")
    res, _ = _run(path, SETTINGS["fixed-step"], start_values={"source.bias": U, "probe.bias": 0.0})
    np.testing.assert_allclose(_states(res), closed_form(res["time"]), rtol=0, atol=rk4_tol())
    np.testing.assert_array_equal(res["probe.y"][1:], res["decay.x[3]"][:-1])


def _switched(t, t_switch=1.0, u_after=-0.5) -> np.ndarray:
    """The closed form for u = U until ``t_switch``, ``u_after`` from there."""
    t = np.asarray(t)
    late = t > t_switch + 1e-9
    x_switch = closed_form(t_switch)[0]
    return np.vstack([closed_form(t[~late]), closed_form(t[late] - t_switch, x_switch, u_after)])


@pytest.mark.parametrize("solver", list(SETTINGS), ids=list(SETTINGS))
def test_an_input_changed_during_the_run_is_held_from_there(tmp_path, decay, solver):
    with cosim.Simulation(_ssp(tmp_path, decay), stop_time=STOP, model_exchange={"decay": SETTINGS[solver]}) as sim:
        sim.step_until(1.0)
        sim.set_value("decay.u", -0.5)
        res = sim.run()
    u = np.where(FINE > 1.0 + 1e-9, -0.5, U)
    tol = rk4_bound(4, largest_norm(_switched(FINE), u)) if solver == "fixed-step" else CVODE_TOL
    assert np.abs(_states(res) - _switched(res["time"])).max() <= tol


@pytest.mark.parametrize("solver", list(SETTINGS), ids=list(SETTINGS))
def test_reset_starts_again_from_the_fmus_defaults_and_the_new_start_values(tmp_path, decay, solver):
    """fmi3Reset, then the second run's start values: an element set in the first run only (x0[1]) is back
    at the FMU's default, although FMI 3.0 sets x0 whole whenever one of its elements is set."""
    with cosim.Simulation(_ssp(tmp_path, decay), stop_time=STOP, parameter_set={"decay.x0[1]": 2.0},
                          model_exchange={"decay": SETTINGS[solver]}) as sim:
        first = sim.run().copy()
        sim.reset(parameter_set={"decay.x0[3]": 0.25})
        second = sim.run().copy()
        assert sim._instances[0].lifecycle.count("fmi3Reset") == 1
    for res, x0 in ((first, np.array([2.0, X0_2, X0[2]])), (second, np.array([X0[0], X0_2, 0.25]))):
        np.testing.assert_array_equal(_states(res)[0], x0)
        tol = rk4_bound(4, largest_norm(closed_form(FINE, x0), U)) if solver == "fixed-step" else CVODE_TOL
        np.testing.assert_allclose(_states(res), closed_form(res["time"], x0), rtol=0, atol=tol)
