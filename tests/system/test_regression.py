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
