"""`stewart-cosim reproduce` end to end, at a coarse resolution: files, keys, and the physics it reports."""
import json

import pytest

from cosim.cli import main

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def reproduced(default_ssp, tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    code = main(["reproduce", str(default_ssp), "--out", str(out), "--points", "4", "--serial", "--no-nonlinear-check",
                 "--no-progress"])
    assert code == 0
    return out, json.loads((out / "results.json").read_text())


def test_writes_report_figures_and_json(reproduced):
    out, _ = reproduced
    for name in ("report.md", "report.html", "results.json", "fig6.png", "fig7.png", "fig8.png", "fig9.png"):
        assert (out / name).stat().st_size > 0, name
    report = (out / "report.md").read_text()
    assert "| paper's claim | our result | agrees? | why not |" in report
    assert "## Where the time went" in report


def test_results_json_has_the_agreed_keys(reproduced):
    _, r = reproduced
    for name in ("passive", "ladrc_100_100", "ladrc_500_100", "ladrc_500_500"):
        c = r["fig6"]["curves"][name]
        assert len(c["w_rad_s"]) == len(c["mag_dB"]) == len(c["phase_deg"]) == 4
    for key in ("open_amplitude_m", "closed_amplitude_m"):
        assert r["fig7"][key] > 0
    for key in ("open_peak_m", "closed_peak_m", "open_settling_s", "closed_settling_s"):
        assert r["fig8"][key] > 0
    assert r["fig9"]["x0.2"]["stable"] is True and len(r["fig9"]["x0.2"]["mag_dB"]) == 4
    assert r["fig9"]["x5"]["stable"] is False and r["fig9"]["x5"]["curve"] is None
    assert set(r["stability_boundary"]) == {"ladrc_100_100", "ladrc_500_100", "ladrc_500_500"}


def test_reports_what_the_physics_gives(reproduced):
    """The numbers the report's claims rest on (independent of the resolution)."""
    _, r = reproduced
    peaks = sorted(p["w_rad_s"] for p in r["fig6"]["passive_peaks"])
    assert peaks[0] == pytest.approx(60.6, rel=5e-3) and peaks[-1] == pytest.approx(116.0, rel=5e-3)
    assert r["fig7"]["ratio_closed_over_open"] == pytest.approx(1 / 695, rel=0.02)
    assert r["fig7"]["limit_active"] is False
    b = r["stability_boundary"]["ladrc_500_500"]
    assert 3.0 < b["largest_stable_scale"] < 5.0  # so the paper's x5 is outside: unstable
    assert all(c["max_abs_dB"] < 0.01 for c in r["crosscheck"].values())
