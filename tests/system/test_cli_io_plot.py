"""``stewart-cosim io`` (inputs and outputs with units and wiring) and ``stewart-cosim plot`` (a result file).

As tests/system/test_cli.py: the ``cli`` fixture calls :func:`stewart_cosim.cli.main` in
this process and returns (exit code, stdout, stderr).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from cosim.ssp import read_ssd
from stewart_cosim.io_cli import _match, read_result_file
from stewart_cosim.plotting import default_signals, group_signals, signals_figure


@pytest.mark.parametrize("command", ["io", "plot"])
def test_help_has_a_description_with_an_example(cli, command):
    code, out, _ = cli(command, "--help")
    assert code == 0 and "example" in out and f"stewart-cosim {command}" in out


# --------------------------------------------------------------------------- io
@pytest.fixture(scope="module")
def table(default_system):
    """The io table of the default system."""
    from stewart_cosim.io_cli import interface_table

    return interface_table(default_system.ssp)


@pytest.mark.fmu
class TestIO:
    def test_json_is_the_table(self, cli, default_system, table):
        code, out, _ = cli("io", default_system.ssp, "--json")
        assert code == 0 and json.loads(out) == json.loads(json.dumps(table))

    def test_every_connection_of_the_ssd_and_nothing_else_connects_an_input(self, default_system, table):
        connections = {f"{c.end_element}.{c.end_connector}": f"{c.start_element}.{c.start_connector}"
                       for c in read_ssd(default_system.ssp).system.connections}
        wired = {f"{comp}.{n}": e["connected_to"] for comp, io in table["components"].items()
                 for n, e in io["inputs"].items()}
        assert {k: v for k, v in wired.items() if v is not None} == connections
        # the default system leaves the disturbance wrench and the reference free on purpose
        assert sorted(k for k, v in wired.items() if v is None) == sorted(
            [f"plant.payload.wrench[{i}]" for i in range(1, 7)] + [f"controller.reference[{i}]" for i in range(1, 7)])

    def test_outputs_feed_exactly_the_inputs_that_name_them(self, table):
        feeds = {f"{comp}.{n}": sorted(e["feeds"]) for comp, io in table["components"].items()
                 for n, e in io["outputs"].items()}
        readers = {}
        for comp, io in table["components"].items():
            for n, e in io["inputs"].items():
                if e["connected_to"]:
                    readers.setdefault(e["connected_to"], []).append(f"{comp}.{n}")
        assert {k: v for k, v in feeds.items() if v} == {k: sorted(v) for k, v in readers.items()}

    @pytest.mark.parametrize("component, kind, name, unit, wiring", [
        pytest.param("plant", "inputs", "leg.force[1]", "N", ("connected_to", "controller.leg.force[1]"), id="force"),
        pytest.param("plant", "inputs", "payload.wrench[4]", "N.m", ("connected_to", None), id="loose-torque"),
        pytest.param("controller", "inputs", "payload.pose[4]", "rad", ("connected_to", "plant.payload.pose[4]"),
                     id="measured-angle"),
        pytest.param("plant", "outputs", "payload.pose[1]", "m", ("feeds", ["controller.payload.pose[1]"]),
                     id="pose-out"),
        pytest.param("excitation", "outputs", "base.velocity[1]", "m/s", ("feeds", ["plant.base.velocity[1]"]),
                     id="base-velocity"),
    ])
    def test_entries_have_type_unit_description_and_wiring(self, table, component, kind, name, unit, wiring):
        e = table["components"][component][kind][name]
        assert e["type"] == "Real" and e["unit"] == unit and f"[{unit}]" in e["description"]
        assert e[wiring[0]] == wiring[1]

    def test_an_unconnected_input_says_what_it_keeps(self, table):
        e = table["components"]["controller"]["inputs"]["reference[1]"]
        assert e["start"] == 0.0 and e["source"] == "resources/controller.ssv"

    def test_text_listing(self, cli, default_system):
        code, out, _ = cli("io", default_system.ssp, "--component", "plant")
        assert code == 0
        assert "plant (resources/StewartPlatform.fmu): 42 inputs, 30 outputs" in out and "controller (" not in out
        line = next(ln for ln in out.splitlines() if ln.split()[:1] == ["leg.force[1]"])
        assert line.split()[:4] == ["leg.force[1]", "Real", "N", "<-"] and "controller.leg.force[1]" in line
        assert "Actuator force along the leg" in line
        assert any(ln.split()[:1] == ["payload.wrench[1]"] and "unconnected (keeps 0.0)" in ln
                   for ln in out.splitlines())

    def test_unknown_component_is_a_usage_error_with_a_suggestion(self, cli, default_system):
        code, _, err = cli("io", default_system.ssp, "--component", "plnat")
        assert code == 2 and "did you mean 'plant'" in err


# --------------------------------------------------------------------------- plot
UNITS = {"plant.payload.pose[1]": "m", "plant.payload.pose[4]": "rad", "controller.leg.force[1]": "N",
         "plant.payload.pose[2]": "m"}


def test_signals_are_grouped_by_component_and_unit_in_their_order():
    names = list(UNITS)
    assert group_signals(names, UNITS) == {
        ("plant", "m"): ["plant.payload.pose[1]", "plant.payload.pose[2]"], ("plant", "rad"): ["plant.payload.pose[4]"],
        ("controller", "N"): ["controller.leg.force[1]"]}
    assert default_signals(names, UNITS, max_panels=2) == [
        "plant.payload.pose[1]", "plant.payload.pose[4]", "plant.payload.pose[2]"]


@pytest.mark.parametrize("patterns, expected", [
    pytest.param(["plant.payload.pose[*]"], ["plant.payload.pose[1]", "plant.payload.pose[4]", "plant.payload.pose[2]"],
                 id="brackets-literal"),
    pytest.param(["plant.payload.pose[1]"], ["plant.payload.pose[1]"], id="exact-name"),
    pytest.param(["*.leg.force?1?", "plant.payload.pose[2]"], ["controller.leg.force[1]", "plant.payload.pose[2]"],
                 id="question-marks-and-two-patterns"),
    pytest.param(["pose"], [], id="no-substring-match"),
])
def test_signal_patterns(patterns, expected):
    assert _match(list(UNITS), patterns) == expected


def test_legends_lie_beside_the_axes_not_over_the_data():
    t = np.linspace(0.0, 1.0, 201)
    data = np.zeros(len(t), dtype=[("time", "f8")] + [(n, "f8") for n in UNITS])
    data["time"] = t
    for k, n in enumerate(UNITS):
        data[n] = np.sin(2 * np.pi * (k + 1) * t)  # peaks in every corner
    fig = signals_figure(data, list(UNITS), UNITS)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    axes = [ax for ax in fig.axes if ax.get_legend() is not None]
    assert len(axes) == 3
    for ax in axes:
        box, legend = ax.get_window_extent(renderer), ax.get_legend().get_window_extent(renderer)
        assert legend.x0 >= box.x1  # right of the axes
    assert axes[-1].get_xlabel() == "time [s]"
    assert [ax.get_ylabel() for ax in axes] == ["plant\n[m]", "plant\n[rad]", "controller\n[N]"]


@pytest.fixture(scope="module")
def files(default_system, tmp_path_factory):
    """A folder with r.csv and r.h5 that `run` wrote (0.05 s of the default system)."""
    from stewart_cosim.cli import main

    folder = tmp_path_factory.mktemp("plot")
    code = main(["run", str(default_system.ssp), "--stop-time", "0.05", "--csv", str(folder / "r.csv"),
                 "--hdf5", str(folder / "r.h5"), "--build-dir", str(default_system.build_dir)])
    assert code == 0
    return folder


@pytest.mark.fmu
class TestPlotFile:
    @pytest.mark.parametrize("name", ["r.csv", "r.h5"])
    def test_reads_what_run_wrote(self, files, name):
        data, units = read_result_file(files / name)
        assert data.dtype.names[:2] == ("time", "plant.payload.pose[1]") and len(data) == 101
        assert units == ({} if name == "r.csv" else {**units, "time": "s", "plant.payload.pose[1]": "m"})

    @pytest.mark.parametrize("name", ["r.csv", "r.h5"])
    def test_plots_the_selected_signals(self, cli, default_system, files, tmp_path, name):
        out = tmp_path / "p.png"
        code, stdout, _ = cli("plot", files / name, "--signals", "plant.payload.pose[*]", "--output", out,
                              "--ssp", default_system.ssp, "--build-dir", default_system.build_dir)
        assert code == 0 and "6 signals" in stdout
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    def test_default_output_next_to_the_file_and_at_most_max_panels(self, cli, default_system, files):
        code, stdout, _ = cli("plot", files / "r.h5", "--max-panels", "2")
        assert code == 0 and (files / "r.png").is_file()
        data, units = read_result_file(files / "r.h5")
        names = default_signals([n for n in data.dtype.names if n != "time"], units, 2)
        assert set(group_signals(names, units)) == {("plant", "m"), ("plant", "rad")}  # the plant's first two
        assert f"({len(names)} signals" in stdout

    def test_a_pattern_that_matches_nothing_is_a_usage_error(self, cli, files):
        code, _, err = cli("plot", files / "r.h5", "--signals", "plant.payload.pos[*]")
        assert code == 2 and "no column matches" in err

    def test_a_missing_file_is_an_error_that_says_what_to_give(self, cli, tmp_path):
        code, _, err = cli("plot", tmp_path / "none.csv")
        assert code == 9 and "no such file" in err
