"""The ``stewart-cosim`` command line on the default system: build, run, validate, params.

Most tests call :func:`stewart_cosim.cli.main` in this process (the ``cli`` fixture: exit
code, stdout, stderr); one runs the installed console script in a fresh folder,
as a user would: ``stewart-cosim build`` then ``stewart-cosim run
stewart-build/StewartIsolation.ssp --stop-time 1``.
"""
from __future__ import annotations

import re

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stewart_cosim.cli import EXIT_CODES, main

REPO = Path(__file__).resolve().parents[2]
H = 5e-4


def read_csv(path: Path) -> np.ndarray:
    """A CSV written by the CLI as a structured array (names as in the header)."""
    with open(path) as f:
        rows = list(csv.reader(f))
    names = rows[0]
    data = np.array([[float(x) for x in r] for r in rows[1:]])
    out = np.zeros(len(data), dtype=[(n, "f8") for n in names])
    for j, n in enumerate(names):
        out[n] = data[:, j]
    return out


def steady_amplitude(res: np.ndarray, name: str, after: float = 0.5) -> float:
    """max |x| over t >= ``after``."""
    return float(np.abs(res[name][res["time"] >= after]).max())


# --------------------------------------------------------------------------- help (no FMU needed)
class TestHelp:
    def test_top_level_help_names_every_command_the_workflow_and_the_exit_codes(self, cli):
        code, out, _ = cli("--help")
        assert code == 0
        for command in ("build", "run", "validate", "params"):
            assert f"    {command} " in out
        assert "typical workflow:" in out and "stewart-cosim run stewart-build/StewartIsolation.ssp --stop-time 1" in out
        for cls, exit_code, _, _ in EXIT_CODES:
            assert re.search(rf"^  {exit_code} +\S", out, re.M), cls

    @pytest.mark.parametrize("command", ["build", "run", "validate", "params"])
    def test_every_command_has_a_description_with_an_example(self, cli, command):
        code, out, _ = cli(command, "--help")
        assert code == 0
        assert "example" in out and f"stewart-cosim {command}" in out

    def test_no_command_prints_help_and_is_a_usage_error(self, cli):
        code, out, _ = cli()
        assert code == 2 and "usage: stewart-cosim" in out

    @pytest.mark.parametrize("argv, message", [
        pytest.param(["run", "--decimation", "0"], "must be >= 1", id="decimation-0"),
        pytest.param(["run", "--stop-time", "-1"], "must be a positive number", id="negative-stop-time"),
        pytest.param(["run", "--scheme", "euler"], "invalid choice", id="unknown-scheme"),
        pytest.param(["frobnicate"], "invalid choice", id="unknown-command"),
        pytest.param(["rnu"], "invalid choice: 'rnu' (choose from 'build', 'run', ", id="mistyped-command"),
        pytest.param(["rnu"], "; did you mean 'run'?", id="mistyped-command-did-you-mean"),
        pytest.param(["run", "--scheme", "jacobbi"], "did you mean 'jacobi'?", id="mistyped-scheme"),
    ])
    def test_usage_errors_exit_2(self, cli, argv, message):
        code, _, err = cli(*argv)
        assert code == 2 and message in err

    def test_registration_hook_adds_a_subcommand(self, cli, monkeypatch):
        import stewart_cosim.cli as C

        def add_parser(sub):
            p = sub.add_parser("hello", help="say hello", description="example: stewart-cosim hello")
            p.set_defaults(func=lambda args: print("hello") or 0)
            return p

        monkeypatch.setattr(C, "COMMANDS", C.COMMANDS + [add_parser])
        code, out, _ = cli("hello")
        assert code == 0 and out == "hello\n"
        assert "hello" in cli("--help")[1]


# --------------------------------------------------------------------------- the user's two commands
@pytest.mark.fmu
def test_build_then_run_closed_loop_at_2khz(default_system, tmp_path):
    """``stewart-cosim build`` then ``stewart-cosim run stewart-build/StewartIsolation.ssp --stop-time 1``.

    The session's FMUs are copied in first, so ``build`` finds them up to date
    (their fingerprints match the sources) and only packs and validates.
    """
    shutil.copytree(default_system.build_dir / "fmus", tmp_path / "stewart-build" / "fmus")
    exe = shutil.which("stewart-cosim", path=os.path.dirname(sys.executable)) or "stewart-cosim"
    build = subprocess.run([exe, "build"], cwd=tmp_path, capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    assert build.stdout.count("up to date") == 3
    assert "OK: stewart-build/StewartIsolation.ssp" in build.stdout
    run = subprocess.run([exe, "run", "stewart-build/StewartIsolation.ssp", "--stop-time", "1"], cwd=tmp_path,
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "2000 steps to t = 1 s" in run.stdout
    assert ("h = 0.0005 s (2000 Hz; from the SSD (org.stewart-cosim)), gauss-seidel: plant -> controller -> "
            "excitation") in run.stdout
    res = read_csv(tmp_path / "stewart-build" / "results" / "run.csv")
    assert len(res) == 2001
    assert np.array_equal(res["time"], np.arange(2001) / 2000)
    # a closed loop of all three: the excitation moves the base, the controller pushes
    assert np.abs(res["excitation.base.pose[1]"]).max() == pytest.approx(1e-4, rel=1e-3)
    assert np.abs(res["controller.leg.force[1]"]).max() > 0.1
    assert {n.split(".")[0] for n in res.dtype.names[1:]} == {"plant", "controller", "excitation"}


# --------------------------------------------------------------------------- run
@pytest.fixture(scope="module")
def runs(default_system, tmp_path_factory):
    """Payload x over 1 s: default (LADRC 500/500), passive, omega_c = 100 (one CLI run each)."""
    out = tmp_path_factory.mktemp("runs")
    variants = {"ladrc": [], "passive": ["--parameter-set", "passive"],
                "omega_c_100": ["--set", "controller.omega_c=100"]}
    results = {}
    for name, extra in variants.items():
        code = main(["run", str(default_system.ssp), "--stop-time", "1", "--output", "plant.payload.pose[1]",
                     "--output", "controller.leg.force[1]", "--csv", str(out / f"{name}.csv"),
                     "--build-dir", str(default_system.build_dir), *extra])
        assert code == 0
        results[name] = read_csv(out / f"{name}.csv")
    return results


@pytest.mark.fmu
class TestRun:
    def test_controller_attenuates_the_base_sine(self, runs):
        passive = steady_amplitude(runs["passive"], "plant.payload.pose[1]")
        active = steady_amplitude(runs["ladrc"], "plant.payload.pose[1]")
        assert passive > 1e-3  # near 24.6 dB of 0.1 mm at the resonance (still building up)
        assert active < passive / 100
        assert np.abs(runs["passive"]["controller.leg.force[1]"]).max() == 0.0

    def test_set_option_changes_the_result(self, runs):
        a, b = runs["ladrc"]["plant.payload.pose[1]"], runs["omega_c_100"]["plant.payload.pose[1]"]
        assert not np.array_equal(a, b)
        # a slower controller attenuates less
        assert steady_amplitude(runs["omega_c_100"], "plant.payload.pose[1]") > steady_amplitude(
            runs["ladrc"], "plant.payload.pose[1]")

    def test_csv_and_hdf5_hold_the_chosen_variables(self, cli, default_system, tmp_path):
        h5py = pytest.importorskip("h5py")
        names = ["plant.payload.pose[1]", "controller.leg.force[2]", "excitation.base.velocity[1]"]
        argv = ["run", default_system.ssp, "--stop-time", "0.1", "--decimation", "4", "--csv", tmp_path / "r.csv",
                "--hdf5", tmp_path / "r.h5", "--build-dir", default_system.build_dir]
        for n in names:
            argv += ["--output", n]
        code, out, _ = cli(*argv)
        assert code == 0
        assert "r.csv  (51 rows x 4 columns)" in out and "r.h5  (51 rows x 4 columns)" in out
        res = read_csv(tmp_path / "r.csv")
        assert list(res.dtype.names) == ["time"] + names
        assert np.allclose(res["time"], np.arange(51) * 4 * H, rtol=0, atol=1e-15)
        with h5py.File(tmp_path / "r.h5") as f:
            ds = f["results"][:]
            assert list(ds.dtype.names) == ["time"] + names
            assert list(f["results"].attrs["units"]) == ["s", "m", "N", "m/s"]
        for n in ["time"] + names:
            assert np.array_equal(ds[n], res[n])  # both exact: repr in the CSV

    def test_default_csv_and_plot(self, cli, default_system, tmp_path, monkeypatch):
        monkeypatch.chdir(tmp_path)
        code, out, _ = cli("run", default_system.ssp, "--stop-time", "0.05", "--plot", "fig/run.png",
                           "--build-dir", default_system.build_dir)
        assert code == 0
        csv_path = default_system.build_dir / "results" / "run.csv"
        assert read_csv(csv_path).dtype.names[1:7] == tuple(f"plant.payload.pose[{i}]" for i in range(1, 7))
        png = (tmp_path / "fig" / "run.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
        assert "final values (t = 0.05 s" in out and "plant.payload.pose[1]" in out

    def test_no_csv(self, cli, default_system, tmp_path):
        code, out, _ = cli("run", default_system.ssp, "--stop-time", "0.01", "--no-csv",
                           "--build-dir", tmp_path)
        assert code == 0 and "csv " not in out and not (tmp_path / "results").exists()

    def test_default_system_is_built_and_packed_on_first_use(self, cli, default_system, tmp_path):
        shutil.copytree(default_system.build_dir / "fmus", tmp_path / "b" / "fmus")
        code, out, err = cli("run", "--stop-time", "0.01", "--build-dir", tmp_path / "b", "--no-csv")
        assert code == 0
        assert (tmp_path / "b" / "StewartIsolation.ssp").is_file()
        assert "packed" in err and "StewartIsolation.ssp" in out

    def test_source_folder_is_packed_with_built_fmus(self, cli, default_system, tmp_path):
        shutil.copytree(default_system.build_dir / "fmus", tmp_path / "b" / "fmus")
        shutil.copytree(REPO / "ssp", tmp_path / "variant")
        code, out, err = cli("run", tmp_path / "variant", "--stop-time", "0.01", "--build-dir", tmp_path / "b",
                             "--no-csv")
        assert code == 0, err
        assert (tmp_path / "b" / "variant.ssp").is_file()
        assert "20 steps" in out


# --------------------------------------------------------------------------- errors
@pytest.mark.fmu
class TestRunErrors:
    @pytest.mark.parametrize("argv, code, names", [
        pytest.param(["--set", "controller.omega_cc=100"], 6, ["'omega_cc'", "Did you mean: 'omega_c'"],
                     id="unknown-set-variable"),
        pytest.param(["--set", "controler.omega_c=100"], 6, ["'controler.omega_c'", "'controller.omega_c'"],
                     id="unknown-set-component"),
        pytest.param(["--set", "controller.omega_c=fast"], 6, ["controller.omega_c is Real"],
                     id="set-value-of-wrong-type"),
        pytest.param(["--set", "controller.omega_c"], 2, ["--set expects component.variable=value"],
                     id="set-without-value"),
        pytest.param(["--output", "plant.payload.pos[1]"], 7, ["'payload.pos[1]'", "'plant.payload.pose[1]'"],
                     id="unknown-output"),
        pytest.param(["--parameter-set", "pasive"], 6,
                     ["no parameter set named 'pasive'; the package's parameter sets are default, ladrc_100_100,",
                      "Did you mean: 'passive'?", "the parameter set is unknown"], id="unknown-parameter-set"),
        pytest.param(["--set", "controller.omega_o=-1"], 3, ["ParameterError", "omega_o = -1.0",
                                                             "must be finite and > 0"],
                     id="parameter-out-of-range"),
    ])
    def test_exit_code_and_message(self, cli, default_system, tmp_path, argv, code, names):
        got, out, err = cli("run", default_system.ssp, "--stop-time", "0.05", "--csv", tmp_path / "r.csv",
                            "--build-dir", tmp_path, *argv)
        assert got == code, err
        for n in names:
            assert n in err
        if code != 2:
            assert any(f"({c.__name__}, exit code {code})" in err for c, k, _, _ in EXIT_CODES if k == code)

    @pytest.mark.parametrize("command", ["run", "validate"])
    def test_a_stepping_order_naming_a_missing_component_is_a_message(self, cli, default_system, tmp_path, command):
        """A hand edit of the SSD's stepping-order annotation: a one-paragraph message, no traceback."""
        import zipfile

        bad = tmp_path / "bad.ssp"
        with zipfile.ZipFile(default_system.ssp) as zin, zipfile.ZipFile(bad, "w") as zout:
            for item in zin.infolist():
                data = zin.read(item)
                if item.filename == "SystemStructure.ssd":
                    data = data.replace(b'component="excitation"', b'component="exitation"')
                zout.writestr(item, data)
        args = ["--stop-time", "0.01", "--build-dir", tmp_path] if command == "run" else []
        got, out, err = cli(command, bad, *args)
        text = out + err
        assert got == (5 if command == "run" else 1), text
        assert "Traceback" not in text
        assert "unknown components 'exitation' (did you mean 'excitation'?)" in text
        assert "Fix the stepping-order annotation" in text

    def test_interrupt_keeps_the_rows_recorded_so_far(self, cli, default_system, tmp_path, monkeypatch):
        """Ctrl-C after the first 200 steps: exit 130, those rows (and t_0) are in the CSV."""
        from cosim.master.simulation import Simulation

        advance = Simulation.advance
        calls = []

        def interrupted(self, n_steps, progress=None):
            calls.append(n_steps)
            if len(calls) > 1:
                raise KeyboardInterrupt
            return advance(self, n_steps, progress)

        monkeypatch.setattr(Simulation, "advance", interrupted)
        code, _, err = cli("run", default_system.ssp, "--stop-time", "1", "--csv", tmp_path / "r.csv",
                           "--build-dir", tmp_path)
        assert code == 130 and "interrupted" in err
        assert f"partial results: 201 rows, t = 0 .. 0.1 s, written to {tmp_path / 'r.partial.csv'}" in err
        assert len(read_csv(tmp_path / "r.partial.csv")) == 201
        assert not (tmp_path / "r.csv").exists()

    def test_missing_ssp(self, cli, tmp_path):
        code, _, err = cli("run", tmp_path / "nothere.ssp")
        assert code == 5 and "nothere.ssp: no such file or folder" in err

    def test_an_fmu_is_not_a_system(self, cli, default_system):
        code, _, err = cli("run", default_system.fmus["LADRC"])
        assert code == 5 and "this is an FMU, not an SSP" in err

    def test_failure_mid_run_keeps_the_partial_result(self, cli, default_system, tmp_path):
        """A 1 km base pulse at t = 0.05 s makes the plant discard the step: exit 3, 101 rows kept."""
        code, out, err = cli("run", default_system.ssp, "--stop-time", "0.2", "--csv", tmp_path / "r.csv",
                             "--plot", tmp_path / "r.png", "--build-dir", tmp_path,
                             "--set", "excitation.signal=pulse", "--set", "excitation.start_time=0.05",
                             "--set", "excitation.amplitude=1000")
        assert code == 3
        assert "fmi2DoStep of component 'plant' returned fmi2Discard at t = 0.05 s" in err
        assert "the payload state diverged" in err  # the FMU's log
        assert "partial results: 101 rows, t = 0 .. 0.05 s, written to" in err
        res = read_csv(tmp_path / "r.partial.csv")
        assert len(res) == 101 and res["time"][-1] == 0.05
        assert (tmp_path / "r.png").is_file()

    def test_a_failed_run_leaves_the_last_complete_file_as_it_was(self, cli, default_system, tmp_path):
        """It used to overwrite r.csv with the header and the one row before the failure; the rows of a
        failed run go to r.partial.csv, and the message says where, not "the exception's .result"."""
        csv = tmp_path / "r.csv"
        code, out, _ = cli("run", default_system.ssp, "--stop-time", "0.05", "--csv", csv, "--build-dir", tmp_path)
        assert code == 0 and f"csv         {csv}  (101 rows" in out
        assert not (tmp_path / "r.partial.csv").exists()  # renamed when the run completed
        good = csv.read_bytes()
        code, _, err = cli("run", default_system.ssp, "--stop-time", "0.05", "--step", "0.00025", "--csv", csv,
                           "--build-dir", tmp_path)
        assert code == 3
        assert csv.read_bytes() == good
        assert (f"partial results: 1 row, t = 0 .. 0 s, written to {tmp_path / 'r.partial.csv'} ({csv}, from the "
                "last complete run, is left as it was)") in err
        assert len(read_csv(tmp_path / "r.partial.csv")) == 1
        assert "exception's .result" not in err
        # the advice fits the cause: the controller asked for a multiple of its sample period
        assert "a step that is a whole multiple of 0.0005 s" in err
        assert "smaller step" not in err.replace("a smaller step does not help", "")
        # the error comes first, then where the results are
        assert err.index("error: an FMI call failed") < err.index("partial results:")

    def test_durable_rows_go_to_the_partial_file_too(self, cli, default_system, tmp_path):
        csv = tmp_path / "d.csv"
        code, _, err = cli("run", default_system.ssp, "--stop-time", "0.05", "--step", "0.00025", "--csv", csv,
                           "--durable", "--build-dir", tmp_path)
        assert code == 3 and not csv.exists()
        assert len(read_csv(tmp_path / "d.partial.csv")) == 1
        code, _, _ = cli("run", default_system.ssp, "--stop-time", "0.05", "--csv", csv, "--durable",
                         "--build-dir", tmp_path)
        assert code == 0 and len(read_csv(csv)) == 101


def test_build_failure_exits_8(cli, tmp_path, monkeypatch):
    import stewart_cosim.build

    def broken(name, out_dir, force=False):
        raise stewart_cosim.build.BuildError(f"FMU {name}: pythonfmu build failed: (simulated)")

    monkeypatch.setattr(stewart_cosim.build, "build_fmu", broken)
    code, _, err = cli("build", "--out", tmp_path)
    assert code == 8
    assert "building an FMU failed (BuildError, exit code 8)" in err and "(simulated)" in err


# --------------------------------------------------------------------------- validate
def _break_connection(folder: Path) -> str:
    ssd = folder / "SystemStructure.ssd"
    text = ssd.read_text()
    ssd.write_text(text.replace('endConnector="leg.force[1]"', 'endConnector="leg.force[7]"', 1))
    return "component 'plant' declares no connector 'leg.force[7]'"


def _break_kind(folder: Path) -> str:
    ssd = folder / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace('kind="input"', 'kind="sideways"', 1))
    return "The value 'sideways' is not an element of the set"


def _break_xml(folder: Path) -> str:
    ssd = folder / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text()[:5000])
    return "not well-formed XML"


def _break_ssv(folder: Path) -> str:
    ssv = folder / "resources" / "plant.ssv"
    ssv.write_text(ssv.read_text().replace("<ssv:Real ", "<ssv:Float ", 1))
    return "plant.ssv, line 5: Element 'ssv:Float': This element is not expected"


def _break_unit(folder: Path) -> str:
    ssd = folder / "SystemStructure.ssd"
    text = ssd.read_text()
    i = text.index('<ssd:Connector name="leg.force[1]" kind="output">')
    j = text.index('unit="N"', i)
    ssd.write_text(text[:j] + 'unit="m"' + text[j + len('unit="N"'):])
    return "connector controller.leg.force[1] declares unit 'm' but the FMU variable's unit is 'N'"


@pytest.mark.fmu
class TestValidate:
    def test_default_system_is_clean(self, cli, default_system):
        code, out, _ = cli("validate", default_system.ssp, "--build-dir", default_system.build_dir)
        assert code == 0
        assert f"OK: {default_system.ssp}" in out
        assert "PROBLEM" not in out
        for what in ("XSD and references", "connections: 42 checked", "initialization", "FMPy validation"):
            assert what in out

    def test_fmus_and_the_source_folder_are_clean(self, cli, default_system):
        code, out, _ = cli("validate", REPO / "ssp", *default_system.fmu_paths, "--build-dir",
                           default_system.build_dir, "-q")
        assert code == 0 and "OK: 4 of 4 valid" in out

    @pytest.mark.parametrize("breaker", [_break_connection, _break_kind, _break_xml, _break_ssv, _break_unit],
                             ids=["unknown-connector", "bad-kind", "malformed-xml", "bad-ssv", "unit-mismatch"])
    def test_a_broken_copy_is_reported(self, cli, default_system, tmp_path, breaker):
        folder = tmp_path / "broken"
        shutil.copytree(REPO / "ssp", folder)
        expected = breaker(folder)
        code, out, _ = cli("validate", folder, "--build-dir", default_system.build_dir)
        assert code == 1
        assert "FAILED: " in out and "PROBLEM" in out
        assert expected in out
        assert "is not in the package" not in out  # the FMUs packing supplies are not missing

    def test_strict_accepts_inputs_set_on_purpose_and_counts_the_others(self, cli, default_system, tmp_path):
        code, out, _ = cli("validate", default_system.ssp, "--strict", "--no-init")
        assert code == 0, out
        # the same system with the reference inputs' values taken out of the bound parameter set
        import re
        import shutil

        folder = tmp_path / "ssp"
        shutil.copytree(REPO / "ssp", folder)
        tuning = folder / "resources" / "controller.ssv"
        text = re.sub(r'<ssv:Parameter name="reference\[\d\]">.*?</ssv:Parameter>\s*', "",
                      tuning.read_text(), flags=re.S)
        assert "reference[1]" not in text
        tuning.write_text(text)
        code, out, _ = cli("validate", folder, "--strict", "--no-init", "--build-dir", default_system.build_dir)
        assert code == 1 and "controller.reference[1] is not connected" in out, out

    def test_an_ssd_file_validates(self, cli, default_system, tmp_path):
        code, out, _ = cli("validate", REPO / "ssp" / "SystemStructure.ssd", "--build-dir",
                           default_system.build_dir, "-q")
        assert code == 0, out


# --------------------------------------------------------------------------- params
@pytest.mark.fmu
class TestParams:
    def params_json(self, cli, default_system, *extra):
        code, out, _ = cli("params", default_system.ssp, "--json", *extra)
        assert code == 0
        return json.loads(out)

    def test_json_has_all_36_joint_coordinates_in_m_from_the_plant_ssv(self, cli, default_system):
        from cosim.ssp import read_ssv

        plant = self.params_json(cli, default_system)["components"]["plant"]
        joints = [f"geometry.{w}_joint[{i},{j}]" for w in ("base", "payload") for i in range(1, 7) for j in (1, 2, 3)]
        assert len(joints) == 36
        shipped = read_ssv(REPO / "ssp" / "resources" / "plant.ssv").as_dict()
        for name in joints:
            entry = plant[name]
            assert entry["unit"] == "m"
            assert entry["source"] == "resources/plant.ssv"
            assert entry["value"] == shipped[name]  # exact: the JSON float round-trips

    def test_every_component_and_its_parameters(self, cli, default_system):
        d = self.params_json(cli, default_system)
        assert set(d["components"]) == {"plant", "controller", "excitation"}
        ctrl, exc = d["components"]["controller"], d["components"]["excitation"]
        assert ctrl["omega_o"] == {**ctrl["omega_o"], "value": 500.0, "unit": "rad/s",
                                   "source": "resources/controller.ssv", "origin": "binding"}
        assert ctrl["model.geometry.base_joint[6,3]"]["source"] == "resources/controller.ssv"
        assert exc["signal"]["value"] == "sine" and exc["frequency"]["value"] == 60.6
        assert d["components"]["plant"]["solver.mode"]["origin"] == "fmu"
        assert d["system"]["step_size"] == 5e-4

    @pytest.mark.parametrize("extra, component, name, value, source", [
        pytest.param(["--parameter-set", "passive"], "controller", "active", False,
                     "parameter set 'passive' (resources/sets/passive.ssv)", id="named-set"),
        pytest.param(["--set", "excitation.amplitude=0.001"], "excitation", "amplitude", 0.001, "--set",
                     id="set-option"),
    ])
    def test_sources_of_run_time_values(self, cli, default_system, extra, component, name, value, source):
        entry = self.params_json(cli, default_system, *extra)["components"][component][name]
        assert entry["value"] == value and entry["source"] == source

    def test_text_listing(self, cli, default_system):
        code, out, _ = cli("params", default_system.ssp, "--component", "controller")
        assert code == 0
        assert "controller (resources/LADRC.fmu):" in out and "plant (" not in out
        line = next(l for l in out.splitlines() if l.split() and l.split()[0] == "omega_c")
        assert line.split()[1:] == ["500.0", "rad/s", "resources/controller.ssv"]

    def test_unknown_component_is_a_usage_error(self, cli, default_system):
        code, _, err = cli("params", default_system.ssp, "--component", "controler")
        assert code == 2 and "did you mean 'controller'" in err

    def test_ssp_option_still_works_with_a_deprecation_note(self, cli, default_system):
        code, out, err = cli("params", "--ssp", default_system.ssp, "--component", "excitation")
        assert code == 0 and "excitation (resources/BaseExcitation.fmu):" in out
        assert "--ssp is deprecated and goes in 0.4; give the system as the first argument" in err
        code, _, err = cli("params", default_system.ssp, "--ssp", default_system.ssp)
        assert code == 2 and "the system is given twice" in err

    def test_unknown_set_name(self, cli, default_system):
        code, _, err = cli("params", default_system.ssp, "--set", "plant.geometry.base_joint[7,1]=0")
        assert code == 6 and "'geometry.base_joint[7,1]'" in err


@pytest.mark.fmu
def test_a_dask_run_keeps_the_console_to_our_output(default_system, tmp_path):
    """`frf` on two Dask process workers: no INFO lines of Dask's scheduler and workers on the console
    (they appear with --verbose)."""
    exe = shutil.which("stewart-cosim", path=os.path.dirname(sys.executable)) or "stewart-cosim"
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    done = subprocess.run([exe, "frf", str(default_system.ssp), "--in", "excitation.base.pose[1]", "--out",
                           "plant.payload.pose[1]", "-p", "passive", "--points", "2", "--workers", "2"],
                          cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "|H| [dB]" in done.stdout
    info = [line for line in done.stderr.splitlines() if "INFO" in line]  # (a Dask WARNING may still show)
    assert not info, done.stderr


BROKEN = {
    "missing-file": lambda d: d / "nowhere.ssp",
    "not-a-zip": lambda d: (d / "notzip.ssp").write_bytes(b"not a zip") and d / "notzip.ssp",
    "bad-xml": lambda d: ((d / "badxml").mkdir(), (d / "badxml" / "SystemStructure.ssd").write_text(
        "<ssd:SystemStructureDescription"))[0] or d / "badxml",
}
SUBCOMMANDS = {
    "run": ["run", "{ssp}", "--stop-time", "0.01"],
    "validate": ["validate", "{ssp}"],
    "params": ["params", "--ssp", "{ssp}"],
    "frf": ["frf", "{ssp}", "--in", "excitation.base.pose[1]", "--out", "plant.payload.pose[1]", "--points", "2"],
    "regress": ["regress", "{ssp}"],
    "reproduce": ["reproduce", "{ssp}", "--points", "2", "--out", "{out}"],
}


@pytest.mark.parametrize("broken", list(BROKEN))
@pytest.mark.parametrize("command", list(SUBCOMMANDS))
def test_every_subcommand_reports_a_broken_system_in_a_short_message(cli, tmp_path, command, broken):
    """No traceback, an exit code that says what failed, and a message of a few lines naming the file."""
    ssp = BROKEN[broken](tmp_path)
    argv = [a.format(ssp=ssp, out=tmp_path / "out") for a in SUBCOMMANDS[command]]
    code, out, err = cli(*argv)
    text = out + err
    assert code != 0, text
    assert "Traceback" not in text
    assert ssp.name in text, text
    assert len(err.strip().splitlines()) <= 6, err
