"""Recorders: structured array, CSV and HDF5 streams, variable selection, decimation."""
from __future__ import annotations

import csv

import numpy as np
import pytest

from cosim import CSVRecorder, HDF5Recorder, MemoryRecorder, Simulation, UnknownVariableError, simulate_ssp

H = 1e-3


@pytest.fixture
def loop_ssp(make_ssp, fmus):
    return make_ssp({"plant": fmus["integrator"], "ctrl": fmus["gain"], "src": fmus["source"]},
                    [("plant.x", "ctrl.u"), ("ctrl.y", "plant.u")])


START = {"plant.x0": 1.0, "ctrl.k": -10.0, "ctrl.bias": 0.0}


@pytest.mark.fmu
class TestStructuredArray:
    def test_default_fields_are_all_outputs(self, loop_ssp):
        res = simulate_ssp(loop_ssp, stop_time=10 * H, step_size=H, start_values=START)
        assert res.shape == (11,)
        assert res.dtype.names == ("time", "plant.x", "ctrl.y", "src.y", "src.count", "src.odd")
        assert res.dtype["plant.x"] == np.float64
        assert res.dtype["src.count"] == np.int32 and res.dtype["src.odd"] == np.bool_
        np.testing.assert_allclose(res["time"], np.arange(11) * H, atol=1e-15)

    def test_selected_variables_in_the_given_order(self, loop_ssp):
        res = simulate_ssp(loop_ssp, stop_time=5 * H, step_size=H, start_values=START,
                           output=["ctrl.u", "plant.x", "ctrl.k"])  # an input and a parameter too
        assert res.dtype.names == ("time", "ctrl.u", "plant.x", "ctrl.k")
        np.testing.assert_array_equal(res["ctrl.k"], -10.0)

    def test_decimation(self, loop_ssp):
        full = simulate_ssp(loop_ssp, stop_time=20 * H, step_size=H, start_values=START)
        dec = simulate_ssp(loop_ssp, stop_time=20 * H, step_size=H, start_values=START, decimation=5)
        assert len(dec) == 5
        np.testing.assert_array_equal(dec, full[::5])

    def test_unknown_output_name(self, loop_ssp):
        with pytest.raises(UnknownVariableError, match=r"no variable 'xx'.*Did you mean: 'plant\.x'"):
            simulate_ssp(loop_ssp, stop_time=H, step_size=H, output=["plant.xx"])

    def test_several_memory_recorders(self, loop_ssp):
        a, b = MemoryRecorder(["plant.x"]), MemoryRecorder(["ctrl.y"], decimation=2)
        with Simulation(loop_ssp, step_size=H, start_values=START, recorders=[a, b], record=False) as sim:
            sim.advance(4)
            assert sim.result is None
        assert len(a.result()) == 5 and len(b.result()) == 3


@pytest.mark.fmu
class TestCSV:
    @pytest.mark.parametrize("decimation, chunk_rows", [
        pytest.param(1, 4096, id="all-one-chunk"),
        pytest.param(1, 3, id="all-small-chunks"),
        pytest.param(4, 2, id="decimated"),
    ])
    def test_full_precision_and_decimation(self, loop_ssp, tmp_path, decimation, chunk_rows):
        path = tmp_path / "out.csv"
        rec = CSVRecorder(path, variables=["plant.x", "ctrl.y", "src.count", "src.odd"], decimation=decimation,
                          chunk_rows=chunk_rows)
        res = simulate_ssp(loop_ssp, stop_time=21 * H, step_size=H, start_values=START, recorders=[rec])
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        assert rows[0] == ["time", "plant.x", "ctrl.y", "src.count", "src.odd"]
        expected = res[::decimation]
        assert len(rows) - 1 == len(expected)
        for row, ref in zip(rows[1:], expected):
            # repr-level text reads back to the identical double: a lossless round trip
            assert float(row[0]) == ref["time"] and float(row[1]) == ref["plant.x"]
            assert float(row[2]) == ref["ctrl.y"]
            assert int(row[3]) == ref["src.count"] and int(row[4]) == int(ref["src.odd"])
        assert rows[2][0] == repr(decimation * H)  # shortest text, no noise digits

    def test_default_variables(self, loop_ssp, tmp_path):
        path = tmp_path / "out.csv"
        simulate_ssp(loop_ssp, stop_time=2 * H, step_size=H, start_values=START, recorders=[CSVRecorder(path)])
        header = path.read_text().splitlines()[0].split(",")
        assert header == ["time", "plant.x", "ctrl.y", "src.y", "src.count", "src.odd"]

    @pytest.mark.parametrize("formatter", [pytest.param(None, id="c"), pytest.param(False, id="repr")])
    @pytest.mark.parametrize("kernel", [pytest.param(True, id="kernel"), pytest.param(False, id="python-loop")])
    def test_reads_back_bit_for_bit_equal_to_the_in_memory_result(self, loop_ssp, tmp_path, formatter, kernel):
        class Recorder(CSVRecorder):
            _use_c = formatter

        path = tmp_path / "out.csv"
        # 3 rows a chunk: blocks from the kernel split across chunks, a last chunk part full
        with Simulation(loop_ssp, step_size=H, start_values=START, kernel=kernel,
                        recorders=[Recorder(path, chunk_rows=3)]) as sim:
            sim.advance(40)
            res = sim.result
        header = path.read_text().splitlines()[0].split(",")
        assert header == list(res.dtype.names)
        data = np.loadtxt(path, delimiter=",", skiprows=1)
        assert data.shape == (len(res), len(res.dtype.names))
        for j, name in enumerate(res.dtype.names):
            if res.dtype[name] == np.float64:
                np.testing.assert_array_equal(data[:, j].view(np.uint64), res[name].view(np.uint64), err_msg=name)
            else:
                np.testing.assert_array_equal(data[:, j], res[name].astype(float), err_msg=name)

    def test_flushed_after_each_advance(self, loop_ssp, tmp_path):
        path = tmp_path / "out.csv"
        with Simulation(loop_ssp, step_size=H, start_values=START, recorders=[CSVRecorder(path)]) as sim:
            sim.advance(3)
            assert len(path.read_text().splitlines()) == 1 + 4


@pytest.mark.fmu
class TestHDF5:
    @pytest.mark.parametrize("decimation", [pytest.param(1, id="all"), pytest.param(3, id="decimated")])
    def test_roundtrip(self, loop_ssp, tmp_path, decimation):
        h5py = pytest.importorskip("h5py")
        path = tmp_path / "out.h5"
        rec = HDF5Recorder(path, decimation=decimation, chunk_rows=4)
        res = simulate_ssp(loop_ssp, stop_time=20 * H, step_size=H, start_values=START, recorders=[rec])
        with h5py.File(path) as f:
            ds = f["results"]
            assert ds.chunks == (4,) and ds.maxshape == (None,)
            data = ds[()]
            assert list(ds.attrs["units"])[0] == "s"
        assert data.dtype.names == res.dtype.names
        np.testing.assert_array_equal(data, res[::decimation])
