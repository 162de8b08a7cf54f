"""The compiled stepping kernel (cosim/kernel) against the master's Python loop: the same bits.

Every comparison runs the same system twice, ``Simulation(kernel=True)`` and
``Simulation(kernel=False)``, and compares everything an observer or recorder saw,
bit for bit: Real, Integer and Boolean connections, a linear transformation, both
schemes, several runs of steps, decimated recorders, a CSV file, a failing FMU and a
refused step, and a time grid that is not exact in 64-bit integers.
"""
from __future__ import annotations

import numpy as np
import pytest

import cosim.master.kernel as sk
from cosim import CosimError, CSVRecorder, FMICallError, MemoryRecorder, Observer, Simulation
from cosim.ssp import Connection, LinearTransformation

H = 1e-3


class EveryStep(Observer):
    """Keeps a copy of the whole bus after every step."""

    def __init__(self):
        self.seen = []

    def step_complete(self, step_index, time, bus):
        self.seen.append((step_index, time, bus.copy()))


@pytest.fixture
def mixed_ssp(make_ssp, fmus):
    """A feedback loop with a linear transformation, and Integer, Boolean and Real inputs of another FMU."""
    comps = {"plant": fmus["integrator"], "ctrl": fmus["gain"], "src": fmus["source"], "disc": fmus["discrete"]}
    loop = Connection("plant", "x", "ctrl", "u", transformation=LinearTransformation(factor=2.0, offset=-0.25))
    return make_ssp(comps, [loop, ("ctrl.y", "plant.u"), ("src.count", "disc.n"), ("src.odd", "disc.flag"),
                            ("src.y", "disc.u")])


START = {"plant.x0": 1.0, "ctrl.k": -3.0, "ctrl.bias": 0.125, "disc.scale": 1.5}


def _run(ssp, tmp_path, tag, kernel, scheme, steps=(7, 1, 42), **kw):
    every, decimated = EveryStep(), MemoryRecorder(decimation=3)
    csv = CSVRecorder(tmp_path / f"{tag}-{kernel}.csv", decimation=2, chunk_rows=5)
    sim = Simulation(ssp, step_size=kw.pop("step_size", H), scheme=scheme, start_values=START, kernel=kernel,
                     recorders=[every, decimated, csv], **kw)
    error = None
    try:
        for n in steps:
            sim.advance(n)
    except FMICallError as e:
        error = e
    used = sim._plan is not None
    result = sim.result
    sim.close()
    return dict(result=result, every=every.seen, decimated=decimated.result(), csv=csv.path.read_bytes(),
                error=error, k=sim.step_index, used=used)


def _assert_same(a, b):
    assert a["used"] and not b["used"], "one run with the kernel, one without"
    assert a["k"] == b["k"]
    for key in ("result", "decimated"):
        x, y = a[key], b[key]
        assert x.dtype == y.dtype and len(x) == len(y)
        for name in x.dtype.names:
            assert np.array_equal(x[name], y[name]), (key, name)  # bits: NaN never appears here
    assert len(a["every"]) == len(b["every"])
    for (k1, t1, bus1), (k2, t2, bus2) in zip(a["every"], b["every"]):
        assert k1 == k2 and t1 == t2 and np.array_equal(bus1, bus2)
    assert a["csv"] == b["csv"]


@pytest.mark.fmu
@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_same_bits_as_the_python_loop(mixed_ssp, tmp_path, scheme):
    with_kernel = _run(mixed_ssp, tmp_path, scheme, True, scheme)
    without = _run(mixed_ssp, tmp_path, scheme, False, scheme)
    _assert_same(with_kernel, without)
    res = with_kernel["result"]
    assert len(res) == 51 and res["time"][-1] == 0.05
    # the run is not trivial: the loop moves, the discrete values change
    assert len(np.unique(res["plant.x"])) > 40 and set(np.unique(res["disc.twice"])) >= {0, 2, 4}
    assert with_kernel["every"][-1][0] == 50 and len(with_kernel["every"]) == 50


@pytest.mark.fmu
def test_default_is_the_kernel(mixed_ssp):
    with Simulation(mixed_ssp, step_size=H, start_values=START) as sim:
        sim.advance(3)
        assert sim.kernel_refusal is None and sim._plan is not None
    with Simulation(mixed_ssp, step_size=H, start_values=START, kernel=False) as sim:
        sim.advance(3)
        assert sim._plan is None and sim.kernel_refusal == "Simulation(kernel=False)"


@pytest.mark.fmu
@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("what", ["fail_time", "discard_time"])
def test_a_failing_fmu_stops_both_at_the_same_step(make_ssp, fmus, tmp_path, scheme, what):
    ssp = make_ssp({"src": fmus["source"], "faulty": fmus["faulty"], "gain": fmus["gain"]},
                   [("src.y", "faulty.u"), ("faulty.y", "gain.u")])
    runs = []
    for kernel in (True, False):
        every, rec = EveryStep(), MemoryRecorder()
        sim = Simulation(ssp, step_size=H, scheme=scheme, start_values={f"faulty.{what}": 0.0123}, kernel=kernel,
                         recorders=[every, rec])
        with pytest.raises(FMICallError) as e:
            sim.advance(100)
        runs.append((e.value, sim.step_index, rec.result(), [k for k, _, _ in every.seen], sim._plan is not None))
        sim.close()
    (e1, k1, r1, s1, used1), (e2, k2, r2, s2, used2) = runs
    assert used1 and not used2
    assert (e1.component, e1.function, e1.status, e1.step_index, e1.time) == \
        (e2.component, e2.function, e2.status, e2.step_index, e2.time) == \
        ("faulty", "fmi2DoStep", 4 if what == "fail_time" else 2, 13, 0.013)
    assert k1 == k2 == 13 and s1 == s2 == list(range(1, 14))
    assert all(np.array_equal(r1[n], r2[n]) for n in r1.dtype.names) and len(r1) == 14


@pytest.mark.fmu
def test_a_time_grid_beyond_int64_goes_through_python_times(mixed_ssp, tmp_path):
    # h = 2**-60 s is 8.673617379884035e-19 as written: t_k = (a + k b) / den with den = 1e34
    h = 2.0 ** -60
    assert not sk.exact_time_grid(1, 8673617379884035, 10 ** 34, 5)
    a = _run(mixed_ssp, tmp_path, "grid", True, "gauss-seidel", steps=(2, 3), step_size=h, start_time=0.1)
    b = _run(mixed_ssp, tmp_path, "grid", False, "gauss-seidel", steps=(2, 3), step_size=h, start_time=0.1)
    _assert_same(a, b)
    assert a["result"]["time"][-1] == 0.1 + 5 * h


@pytest.mark.fmu
def test_without_a_compiler_the_python_loop_runs(mixed_ssp, tmp_path, monkeypatch):
    monkeypatch.setattr(sk, "_loaded", {})  # forget the kernel this process has loaded
    monkeypatch.setenv("STEWART_COSIM_CACHE", str(tmp_path / "cache"))  # and the compiled copy
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))  # no cc, gcc or clang
    monkeypatch.delenv("CC", raising=False)
    with Simulation(mixed_ssp, step_size=H, start_values=START) as sim:
        sim.advance(5)
        assert sim._plan is None and "no C compiler found" in sim.kernel_refusal
        assert "Python loop" in sim.kernel_refusal
        kept = sim.result
    with pytest.raises(CosimError, match=r"kernel=True.*no C compiler found"):
        with Simulation(mixed_ssp, step_size=H, start_values=START, kernel=True) as sim:
            sim.advance(1)
    monkeypatch.undo()
    with Simulation(mixed_ssp, step_size=H, start_values=START, kernel=True) as sim:
        sim.advance(5)
        assert all(np.array_equal(kept[n], sim.result[n]) for n in kept.dtype.names)


@pytest.mark.fmu
def test_environment_switch(mixed_ssp, monkeypatch):
    monkeypatch.setenv("STEWART_COSIM_KERNEL", "0")
    with Simulation(mixed_ssp, step_size=H, start_values=START) as sim:
        sim.advance(2)
        assert sim._plan is None and "STEWART_COSIM_KERNEL=0" in sim.kernel_refusal
    with Simulation(mixed_ssp, step_size=H, start_values=START, kernel=True) as sim:  # the argument wins
        sim.advance(2)
        assert sim._plan is not None
