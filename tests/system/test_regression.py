"""Regression: the default system reproduces its stored references (tests/data/reference)."""
import numpy as np
import pytest

from stewart_cosim.experiments import regress

pytestmark = pytest.mark.fmu


@pytest.mark.parametrize("name", ["sine", "shock"])
def test_time_scenarios_match_their_references(default_ssp, name):
    (result,) = regress.run_scenarios(default_ssp, names=[name])
    assert result.error is None, result.error
    failed = [c for c in result.checks if not c.passed]
    assert not failed, regress.table([result])


def test_fig6_coarse_matches_its_reference(default_ssp):
    (result,) = regress.run_scenarios(default_ssp, names=["fig6_coarse"], cluster=2)
    assert result.error is None, result.error
    assert all(c.passed for c in result.checks), regress.table([result])


def test_a_changed_system_fails_loudly(default_ssp, tmp_path):
    """A 2 % change of the leg damping moves the sine run out of its band, and the JUnit report says so."""
    (result,) = regress.run_scenarios(default_ssp, names=["sine"],
                                      set_values={f"plant.leg.damping[{i}]": 49.12 * 1.02 for i in range(1, 7)})
    assert not result.passed
    junit = tmp_path / "r.xml"
    regress.write_junit([result], junit)
    text = junit.read_text()
    assert "<failure" in text and "plant.payload.pose[1]" in text


def test_band_logic_on_synthetic_signals():
    t = np.linspace(0, 1, 101)
    ref = np.sin(2 * np.pi * t)
    ok = regress._band_check("s", "y", t, ref + 1e-7, ref, regress.Band(rtol=1e-6))
    bad = regress._band_check("s", "y", t, ref + 1e-5, ref, regress.Band(rtol=1e-6))
    shifted = regress._band_check("s", "y", t, np.roll(ref, 1), ref, regress.Band(rtol=1e-3, dx=1))
    assert ok.passed and not bad.passed and shifted.passed
    assert bad.worst == pytest.approx(1e-5)


def test_update_refuses_a_tree_with_uncommitted_changes(default_ssp, tmp_path, monkeypatch, capsys):
    """References must name a commit someone can check out: --update from a changed tree is refused
    (nothing written) unless asked for, and then the README says '+changes'."""
    from stewart_cosim.cli import main
    from stewart_cosim.experiments import reproduce

    monkeypatch.setattr(reproduce, "_git_commit", lambda: "abc1234+changes")
    refs = tmp_path / "refs"
    code = main(["regress", str(default_ssp), "--update", "--reference", str(refs), "--scenario", "sine"])
    assert code == 2
    err = capsys.readouterr().err
    assert "uncommitted changes (abc1234+changes)" in err and "--allow-uncommitted" in err
    assert not refs.exists()
    code = main(["regress", str(default_ssp), "--update", "--reference", str(refs), "--scenario", "sine",
                 "--allow-uncommitted"])
    assert code == 0
    assert "abc1234+changes" in (refs / "README.md").read_text()
    monkeypatch.setattr(reproduce, "_git_commit", lambda: "abc1234")
    code = main(["regress", str(default_ssp), "--update", "--reference", str(refs), "--scenario", "sine"])
    assert code == 0
    assert "commit `abc1234`" in (refs / "README.md").read_text()


# --------------------------------------------------------------------------- the band's parts
def test_rtol_replaces_the_relative_part_only():
    band = regress.SCENARIOS["sine"].band
    assert band.replace(rtol=0.02) == regress.Band(rtol=0.02, atol=band.atol, dx=band.dx)
    assert band.replace(atol=1e-9, dx=2) == regress.Band(rtol=band.rtol, atol=1e-9, dx=2)
    assert band.replace() == band


def _noisy_references(tmp_path, signal, noise):
    """The stored sine reference with ``noise`` added to one signal: another machine's rounding."""
    refs = tmp_path / "refs"
    refs.mkdir(parents=True)
    data = regress.read_table(regress.REFERENCE_DIR / "sine.csv")
    data[signal] = data[signal] + noise
    regress.write_table(refs / "sine.csv", data)
    return refs


def test_rtol_keeps_the_floor_of_a_signal_that_is_rounding_noise(default_ssp, tmp_path, cli):
    """The README's swap check on the unmodified system: the payload's y under the x sine is rounding
    noise (range ~1e-21 m), so another machine's doubles differ from the references by as much as the
    signal's range. With `--rtol 0.02` alone the band was 2 % of that range (4e-23 m) and the check
    failed (`plant.payload.pose[2] FAIL 1.32e-21`); it keeps the absolute floor 1e-15 m now."""
    refs = _noisy_references(tmp_path, "plant.payload.pose[2]", 1.32e-21)
    code, out, err = cli("regress", default_ssp, "--rtol", "0.02", "--reference", refs, "--scenario", "sine",
                         "--serial")
    assert code == 0, out + err
    assert "all scenarios pass" in out
    # a real change still fails: 1e-6 m on the payload x (2 % of its range is 1e-7 m)
    refs2 = _noisy_references(tmp_path / "b", "plant.payload.pose[1]", 1e-6)
    code, out, _ = cli("regress", default_ssp, "--rtol", "0.02", "--reference", refs2, "--scenario", "sine",
                       "--serial")
    assert code == 1 and "plant.payload.pose[1]    FAIL" in out


# --------------------------------------------------------------------------- a system that names its variables otherwise
@pytest.fixture(scope="module")
def vendor_build(tmp_path_factory):
    """A build folder with the default FMUs and the native LADRCVendor (needs a C compiler)."""
    from cosim.fmi.compile import CompilerNotFound
    from stewart_cosim.system import SSP_SOURCE, runnable_ssp

    build_dir = tmp_path_factory.mktemp("vendor_regress")
    try:
        runnable_ssp(SSP_SOURCE / "vendor_controller.ssd", build_dir)
    except CompilerNotFound as e:
        pytest.skip(f"the vendor controller is a native FMU: {e}")
    return build_dir


def test_a_vendor_controller_is_compared_through_its_connections(vendor_build, cli):
    """vendor_controller.ssd's controller has y[i]/u[i] (mN) for payload.pose[i]/leg.force[i] (N): the
    scenarios' controller.leg.force[i] is what feeds plant.leg.force[i], here 0.001 * controller.u[i].
    It used to end both time scenarios with UnknownVariableError, the message cut off at 60 characters."""
    from stewart_cosim.system import SSP_SOURCE

    code, out, err = cli("regress", SSP_SOURCE / "vendor_controller.ssd", "--build-dir", vendor_build,
                         "--scenario", "sine", "--serial")
    assert code == 0, out + err
    for i in range(1, 7):
        assert f"controller.leg.force[{i}] = 0.001 * controller.u[{i}]  pass" in out
    assert "UnknownVariableError" not in out


def test_a_signal_the_system_cannot_give_is_skipped_and_said(vendor_build):
    from stewart_cosim.system import SSP_SOURCE, runnable_ssp

    ssp = runnable_ssp(SSP_SOURCE / "vendor_controller.ssd", vendor_build).path
    sources = regress.signal_sources(ssp, ["plant.payload.pose[1]", "controller.leg.force[2]",
                                           "controller.estimate.pose[1]", "controller.nothing"])
    assert sources["plant.payload.pose[1]"].direct
    assert (sources["controller.leg.force[2]"].source, sources["controller.leg.force[2]"].factor) == \
        ("controller.u[2]", 0.001)
    assert sources["controller.nothing"].source is None
    assert "not a variable of this system" in sources["controller.nothing"].reason
    checks = regress.compare("sine", {"time": np.zeros(1)}, {"time": np.zeros(1)},
                             sources={n: regress.SignalSource(n, None, reason="not here")
                                      for n in regress.SCENARIOS["sine"].output})
    result = regress.ScenarioResult("sine", checks)
    assert result.passed and all(c.skipped for c in checks)
    text = regress.table([result])
    assert "sine: skipped plant.payload.pose[1]: not here" in text
    assert "(12 signal(s) skipped, not compared)" in text


def test_the_console_shows_a_scenario_error_in_full(tmp_path):
    message = ("UnknownVariableError: component 'controller' has no variable 'leg.force[1]'. Did you mean: "
               "'controller.reference[1]', 'controller.y[1]', 'controller.u[1]'?")
    text = regress.table([regress.ScenarioResult("sine", error=message)])
    assert f"sine: error: {message}" in text
