"""Algebraic loops: found from the FMUs' ModelStructure, solved by iteration at every communication point.

The systems are rings of the affine test FMU (``loop_fmu/affine.c``: ``y = a u + b + c u^3``,
with direct feedthrough), whose solutions are known in closed form: two blocks
``y1 = a1 u1 + b1``, ``y2 = a2 u2 + b2`` wired ``y1 -> u2``, ``y2 -> u1`` agree when
``y1 = (a1 b2 + b1) / (1 - a1 a2)`` and ``y2 = a2 y1 + b2``.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from cosim import Simulation
from cosim.master.loops import AlgebraicLoopError, find_loops

sys.path.insert(0, str(Path(__file__).resolve().parent / "loop_fmu"))
from build_affine import build_affine  # noqa: E402

H = 1e-3


@pytest.fixture(scope="module")
def affine(tmp_path_factory):
    out = tmp_path_factory.mktemp("affine")
    return {kind: build_affine(out, kind) for kind in ("declared", "absent", "none")}


def _ring(make_ssp, fmu_a, fmu_b=None):
    return make_ssp({"A": fmu_a, "B": fmu_b or fmu_a}, [("A.y", "B.u"), ("B.y", "A.u")], step_size=H)


def _closed_form(a1, b1, a2, b2):
    y1 = (a1 * b2 + b1) / (1 - a1 * a2)
    return y1, a2 * y1 + b2


def _start(a1, b1, a2, b2, c1=0.0, c2=0.0):
    return {"A.a": a1, "A.b": b1, "A.c": c1, "B.a": a2, "B.b": b2, "B.c": c2}


@pytest.mark.parametrize("gains, newton", [((0.5, 1.0, -0.8, 2.0), False), ((0.9, -0.25, 0.95, 0.5), True)])
def test_a_contracting_loop_converges_to_the_closed_form(make_ssp, affine, gains, newton):
    """Loop gain -0.4: fixed-point iteration; 0.855: it contracts too slowly and Newton takes over.
    The loop of initialization mode (``InitialUnknowns``) is solved from the start values; the
    loop between steps then holds at every point."""
    ssp = _ring(make_ssp, affine["declared"])
    y1, y2 = _closed_form(*gains)
    with Simulation(ssp, start_values=_start(*gains)) as sim:
        assert [lp.components for lp in sim.loops] == [("A", "B")]
        assert [lp.components for lp in sim.initial_loops] == [("A", "B")] and sim.initial_loops[0].initial
        assert set(sim.loops[0].connections) == {"A.y -> B.u", "B.y -> A.u"}
        sim.advance(20)
        res = sim.result
        init, stats = sim.initial_loop_statistics[0], sim.loop_statistics[0]
        assert sim.kernel_refusal is not None and "algebraic loop" in sim.kernel_refusal
    # every point, t = 0 included, holds the loop's solution
    assert np.allclose(res["A.y"], y1, rtol=1e-9, atol=0) and np.allclose(res["B.y"], y2, rtol=1e-9, atol=0)
    assert init.points == 1 and (init.newton_points > 0) == newton and init.max_iterations > 2
    assert stats.points == 21 and stats.max_iterations <= 2  # consistent from t = 0 on, nothing changes
    assert max(init.max_residual, stats.max_residual) <= 1e-10 * max(abs(y1), abs(y2)) + 1e-14


def test_a_loop_of_gain_above_one_is_solved_by_newton(make_ssp, affine):
    gains = (2.0, 1.0, 1.5, 0.5)  # a1 a2 = 3: fixed-point iteration diverges; y1 = y2 = -1
    ssp = _ring(make_ssp, affine["declared"])
    with Simulation(ssp, start_values=_start(*gains)) as sim:
        sim.advance(2)
        sim.set_value("A.b", 4.0)  # a tunable parameter changed between steps: the loop moves at t = 3 ms
        sim.advance(3)
        res, stats = sim.result, sim.loop_statistics[0]
    y1, y2 = _closed_form(*gains)
    z1, z2 = _closed_form(2.0, 4.0, 1.5, 0.5)
    assert np.allclose(res["A.y"][:3], y1, rtol=1e-9, atol=0) and np.allclose(res["B.y"][:3], y2, rtol=1e-9, atol=0)
    assert np.allclose(res["A.y"][3:], z1, rtol=1e-9, atol=0) and np.allclose(res["B.y"][3:], z2, rtol=1e-9, atol=0)
    assert stats.newton_points == 1 and stats.points == 6


def test_a_nonlinear_loop_converges_to_a_consistent_point(make_ssp, affine):
    start = _start(0.5, 1.0, -0.8, 2.0, c1=0.05, c2=-0.02)
    ssp = _ring(make_ssp, affine["declared"])
    with Simulation(ssp, start_values=start) as sim:
        sim.advance(3)
        res = sim.result
    y1, y2 = res["A.y"][-1], res["B.y"][-1]
    # each block's output is its function of the other's output, to the loop's tolerance
    assert abs(y1 - (0.5 * y2 + 1.0 + 0.05 * y2 ** 3)) <= 1e-9 * abs(y1)
    assert abs(y2 - (-0.8 * y1 + 2.0 - 0.02 * y1 ** 3)) <= 1e-9 * abs(y2)


def test_delay_breaks_the_loop_by_one_step_as_before(make_ssp, affine):
    gains = (0.5, 1.0, -0.8, 2.0)
    ssp = _ring(make_ssp, affine["declared"])
    y1, _ = _closed_form(*gains)
    with Simulation(ssp, start_values=_start(*gains), algebraic_loops="delay") as sim:
        sim.advance(3)
        res = sim.result
        assert sim.loops and sim.loop_statistics == []
        assert sim.kernel_refusal is None  # no iteration: the compiled kernel steps it
    assert not np.allclose(res["A.y"][1:], y1, rtol=1e-6)  # one step late: not the loop's solution


def test_a_loop_without_solution_stops_the_run_naming_it_and_keeps_the_rows(make_ssp, affine):
    ssp = _ring(make_ssp, affine["declared"])
    sim = Simulation(ssp, start_values=_start(0.5, 1.0, -0.8, 2.0))
    sim.advance(4)
    sim.set_value("A.a", 1.0)  # y1 = y2 + 1, y2 = y1 + 1: no solution, I - J singular
    sim.set_value("B.a", 1.0)
    sim.set_value("B.b", 1.0)
    with pytest.raises(AlgebraicLoopError) as info:
        sim.advance(3)
    e = info.value
    assert e.loop.components == ("A", "B") and e.step_index == 5 and e.time == pytest.approx(5 * H)
    msg = str(e)
    assert "A.y -> B.u" in msg and "did not converge at t = 0.005 s" in msg and "--loops delay" in msg
    assert e.result is not None and len(e.result) == 5  # t = 0 .. 4 ms kept
    sim.close()


def test_outputs_without_dependencies_depend_on_every_input(make_ssp, affine):
    gains = (0.5, 1.0, -0.8, 2.0)
    ssp = _ring(make_ssp, affine["absent"], affine["declared"])
    y1, y2 = _closed_form(*gains)
    with Simulation(ssp, start_values=_start(*gains)) as sim:
        assert len(sim.loops) == 1 and sim.loops[0].undeclared == ("A",)
        assert "A declares no output dependencies" in str(sim.loops[0])
        sim.advance(2)
        assert np.allclose(sim.result["A.y"], y1, rtol=1e-9) and np.allclose(sim.result["B.y"], y2, rtol=1e-9)


def test_a_block_that_claims_no_feedthrough_hides_the_loop(make_ssp, affine):
    """The control: ``dependencies=""`` on one block (a false claim here) leaves no loop, and the
    run is one step late, as with ``delay``: the detection above is what makes the difference."""
    gains = (0.5, 1.0, -0.8, 2.0)
    ssp = _ring(make_ssp, affine["none"], affine["declared"])
    y1, _ = _closed_form(*gains)
    with Simulation(ssp, start_values=_start(*gains)) as sim:
        assert sim.loops == [] and sim.loop_statistics == []
        sim.advance(3)
        assert not np.allclose(sim.result["A.y"][1:], y1, rtol=1e-6)


def test_a_chain_through_feedthrough_is_no_loop(make_ssp, affine, fmus):
    ssp = make_ssp({"src": fmus["source"], "A": affine["declared"], "B": affine["declared"]},
                   [("src.y", "A.u"), ("A.y", "B.u")], step_size=H)
    with Simulation(ssp) as sim:
        assert sim.loops == []


def test_a_ring_through_a_component_without_feedthrough_is_no_loop(make_ssp, affine, fmus):
    """The integrator's output is its state (``dependencies=""``): the ring is broken there."""
    ssp = make_ssp({"I": fmus["integrator"], "A": affine["declared"]}, [("I.x", "A.u"), ("A.y", "I.u")],
                   step_size=H)
    with Simulation(ssp) as sim:
        assert sim.loops == []
        sim.advance(2)
        assert sim.kernel_refusal is None


def test_find_loops_lists_two_separate_loops(make_ssp, affine):
    ssp = make_ssp({"A": affine["declared"], "B": affine["declared"], "C": affine["declared"],
                    "D": affine["declared"]},
                   [("A.y", "B.u"), ("B.y", "A.u"), ("C.y", "D.u"), ("D.y", "C.u")], step_size=H)
    with Simulation(ssp) as sim:
        loops = find_loops(sim.order, sim.model_descriptions, sim.links)
        assert [lp.components for lp in loops] == [("A", "B"), ("C", "D")]
        sim.advance(1)
        assert len(sim.loop_statistics) == 2


def test_validate_and_run_report_the_loop(make_ssp, affine, tmp_path, capsys):
    from stewart_cosim.cli import main

    ssp = _ring(make_ssp, affine["declared"])
    assert main(["validate", str(ssp)]) == 0
    out = capsys.readouterr().out
    assert "algebraic loops: 1 found" in out and "A.y -> B.u" in out
    assert main(["run", str(ssp), "--stop-time", "0.01", "--no-csv", "--set", "A.b=1", "--set", "B.b=2",
                 "--set", "B.a=-0.8"]) == 0
    out = capsys.readouterr().out
    assert "solved by iteration at every communication point" in out
    assert "A, B: 11 points" in out
    assert main(["run", str(ssp), "--stop-time", "0.01", "--no-csv", "--loops", "delay"]) == 0
    assert "broken by a one-step delay" in capsys.readouterr().out
