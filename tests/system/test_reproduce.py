"""`stewart-cosim reproduce` end to end, at a coarse resolution: files, keys, and the physics it reports."""
import json
import re

import numpy as np
import pytest

import stewart_cosim.experiments.reproduce as R
from stewart_cosim.cli import main

pytestmark = pytest.mark.fmu

#: the figures of the module's reproduction, {"fig6": (figure, axes), ...}, kept as they were saved
FIGURES = {}


@pytest.fixture(scope="module")
def reproduced(default_ssp, tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    save = R._save

    def keep(fig, ax, path, which="major"):
        FIGURES[path.stem] = (fig, ax)
        save(fig, ax, path, which)

    with pytest.MonkeyPatch.context() as m:
        m.setattr(R, "_save", keep)
        code = main(["reproduce", str(default_ssp), "--out", str(out), "--points", "4", "--serial",
                     "--no-nonlinear-check", "--no-progress"])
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


def test_the_headline_numbers_as_the_readme_states_them(reproduced):
    """README.md's "What the reproduction finds", each number at the precision it is written with."""
    _, r = reproduced
    assert f"{1 / r['fig7']['ratio_closed_over_open']:.0f}" == "695"
    assert f"{1 / r['fig8']['peak_ratio_closed_over_open']:.1f}" == "7.5"
    b = r["stability_boundary"]["ladrc_500_500"]
    assert (f"{b['smallest_stable_scale']:.2f}", f"{b['largest_stable_scale']:.1f}") == ("0.18", "3.6")
    v = r["vs_passive"]["ladrc_500_500"]
    assert f"{v['attenuation_dB_at_1_rad_s']:.1f}" == "69.5"
    assert f"{v['attenuation_dB_at_60.6_rad_s']:.1f}" == "32.2"
    assert f"{v['max_dB_vs_passive_from_300_rad_s']:.1f}" == "5.9"
    assert [f"{x:.0f}" for x in v["crosses_passive_at_rad_s"]] == ["328"]
    v = r["vs_passive"]["ladrc_100_100"]
    assert [f"{x:.0f}" for x in v["crosses_passive_at_rad_s"]] == ["86", "106", "140"]
    assert v["min_dB_vs_passive_from_300_rad_s"] > 0  # above the passive curve from 140 rad/s on
    assert f"{r['passive']['plateau_dB']:.1f}" == "-10.6"
    smooth = [d for d in r["fig8"]["edges"].values() if d["edge_s"] > 0]
    assert len(smooth) == 2
    assert {f"{abs(d[loop]['during_pulse_extreme_m']) * 1e3:.2f}" for d in smooth for loop in ("open", "closed")} \
        == {"0.29"}
    six = r["transmissibility_6x6"]["cases"]
    p, c = six["passive"]["findings"], six["ladrc_500_500"]["findings"]
    assert (f"{p['sigma_over_x_dB']:.1f}", f"{p['sigma_max_peak']['dB']:.1f}", f"{p['sigma_max_peak']['w_rad_s']:.1f}") \
        == ("10.2", "34.8", "60.6")
    assert f"{c['sigma_over_x_dB']:.1f}" == "3.4"
    assert max(k["agreement"]["max_element_rel_error"] for k in six.values()) < 1e-5
    if r["mujoco"]["ran"]:
        assert r["mujoco"]["max_abs_dB"] < 4e-4 and r["mujoco"]["max_column_rel_error"] < 1e-3


def test_the_report_states_the_passive_plateau_and_the_value_at_1000_rad_s_apart(reproduced):
    """Two numbers describe the passive curve's high end: its value at 1000 rad/s (the end of Fig. 6's grid, the
    2 kHz loop) and its limit as the frequency goes to infinity (the continuous model); they differ by 0.2 dB,
    so the report names each wherever it gives it, and gives each the same value everywhere."""
    out, r = reproduced
    report = (out / "report.md").read_text(encoding="utf-8")
    p = r["passive"]
    assert r["analytic_dense"]["w_rad_s"][-1] == 1000.0
    at_1000 = r["analytic_dense"]["passive"]["mag_dB"][-1]
    plateaus = re.findall(r"levels off at (-?\d+\.\d) dB( \(its limit as ω → ∞ in the continuous model)?", report)
    assert len(plateaus) >= 3  # two claims and the Fig. 8 text
    assert all(v == f"{p['plateau_dB']:.1f}" and named for v, named in plateaus)
    # every value at 1000 rad/s says where it comes from, and it is one value
    values = re.findall(r"(-?\d+\.\d) dB at 1000 rad/s( \(the 2 kHz loop, analytic)?", report)
    values += re.findall(r"at 1000 rad/s, the right end of Fig. 6, it is (-?\d+\.\d) dB( \(the 2 kHz loop, analytic)?",
                         report)
    passive_rows = [v for v in values if v[0] != f"{p['massless_legs']['transmissibility_dB']['1000']:.1f}"]
    assert len(passive_rows) >= 2 and all(named for _, named in passive_rows)
    assert {v for v, _ in passive_rows} == {f"{at_1000:.1f}"}
    assert passive_rows[0][0] != f"{p['plateau_dB']:.1f}"  # the reason both are named: they differ


def _legends(ax_or_axes):
    import numpy as np

    return [a for a in np.atleast_1d(ax_or_axes) if a.get_legend() is not None]


@pytest.mark.parametrize("name", ["fig6", "fig9"])
def test_frequency_axes_are_omega_in_rad_s(reproduced, name):
    import numpy as np

    fig, ax = FIGURES[name]
    assert np.atleast_1d(ax)[-1].get_xlabel() == r"$\omega$ [rad/s]"
    for a in np.atleast_1d(ax):
        texts = [a.get_xlabel(), a.get_ylabel()] + ([t.get_text() for t in a.get_legend().get_texts()]
                                                    if a.get_legend() else [])
        assert not any(re.search(r"\bw(_[oc])?\b", t) for t in texts), texts


@pytest.mark.parametrize("name", ["fig6", "fig7", "fig8", "fig9"])
def test_legends_lie_beside_the_axes_not_over_the_data(reproduced, name):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig, ax = FIGURES[name]
    canvas = FigureCanvasAgg(fig)  # the saved figure was closed: a canvas of its own to measure it
    canvas.draw()
    renderer = canvas.get_renderer()
    axes = _legends(ax)
    assert axes
    for a in axes:
        assert a.get_legend().get_window_extent(renderer).x0 >= a.get_window_extent(renderer).x1


def test_fig8_labels_the_force_limit(reproduced):
    _, ax = FIGURES["fig8"]
    labels = [t.get_text() for t in ax[2].get_legend().get_texts()]
    assert any("50 N" in t and "limit" in t for t in labels), labels


def test_fig9_says_unstable_in_its_legend_not_over_the_curve(reproduced):
    _, r = reproduced
    assert r["fig9"]["x5"]["stable"] is False  # the default tuning's x5 is outside the boundary
    _, ax = FIGURES["fig9"]
    assert not ax.texts  # no note drawn inside the axes
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("UNSTABLE" in t and "x5" in t for t in labels), labels


@pytest.fixture(scope="module")
def lighter_stators(default_ssp, tmp_path_factory):
    """The same reproduction with the stators at half their mass (``--set plant.leg.lower.mass=0.58``)."""
    out = tmp_path_factory.mktemp("reproduce_light")
    code = main(["reproduce", str(default_ssp), "--out", str(out), "--points", "4", "--serial", "--no-nonlinear-check",
                 "--no-progress", "--no-mujoco", "--set", "plant.leg.lower.mass=0.58"])
    assert code == 0
    return out, json.loads((out / "results.json").read_text())


def test_a_lighter_stator_moves_the_reports_numbers(reproduced, lighter_stators):
    """The report's physics numbers come from the model it runs: half the stator mass, other numbers."""
    (out0, r0), (out1, r1) = reproduced, lighter_stators
    assert r1["provenance"]["settings"]["start_values"] == {"plant.leg.lower.mass": "0.58"}  # as given
    assert r1["passive"]["leg_mass_kg"]["lower"] == 0.58 and r0["passive"]["leg_mass_kg"]["lower"] == 1.16
    assert r1["passive"]["plateau_dB"] < r0["passive"]["plateau_dB"] - 1.0
    assert r1["passive"]["x_mode"]["w_rad_s"] > r0["passive"]["x_mode"]["w_rad_s"]
    assert r1["passive"]["massless_legs"] == r0["passive"]["massless_legs"]
    report0, report1 = ((o / "report.md").read_text() for o in (out0, out1))
    for r, report in ((r0, report0), (r1, report1)):
        p = r["passive"]
        assert f"levels off at {p['plateau_dB']:.1f} dB" in report
        assert f"zeta = {p['x_mode']['zeta']:.3f} at {p['x_mode']['w_rad_s']:.1f} rad/s" in report
        assert f"({p['leg_mass_kg']['lower']:.3g} kg stators" in report
    assert f"levels off at {r0['passive']['plateau_dB']:.1f} dB" not in report1
    # the co-simulation ran the lighter plant too: the analytic loops still agree with it
    assert all(c["max_abs_dB"] < 0.01 for c in r1["crosscheck"].values())
    d0 = r0["fig8"]["edges"]["0.5 ms"]["open"]["during_pulse_over_base_peak"]
    d1 = r1["fig8"]["edges"]["0.5 ms"]["open"]["during_pulse_over_base_peak"]
    assert abs(d1) < abs(d0) - 0.05  # less stator inertia, a smaller excursion during the pulse


def test_reproduce_refuses_a_start_value_outside_the_plant(default_ssp, tmp_path, capsys):
    code = main(["reproduce", str(default_ssp), "--out", str(tmp_path), "--points", "4", "--serial",
                 "--no-progress", "--set", "controller.omega_c=100"])
    assert code == 2
    err = capsys.readouterr().err
    assert "controller.omega_c" in err and "plant.*" in err and "controller.model.*" in err
    assert not (tmp_path / "results.json").exists()


def test_the_mujoco_check_is_cited_when_it_ran(reproduced):
    """With MuJoCo installed the report runs the independent transmissibility check and quotes its numbers."""
    pytest.importorskip("mujoco")
    out, r = reproduced
    m = r["mujoco"]
    assert m["ran"] is True and m["within_band"] is True
    assert {p["axis"] for p in m["points"]} == {0, 4} and len(m["points"]) == 16
    assert min(p["w_rad_s"] for p in m["points"]) == 1.0 and max(p["w_rad_s"] for p in m["points"]) == 3000.0
    report = (out / "report.md").read_text()
    assert "## Independent check: MuJoCo" in report
    assert f"Largest column difference {m['max_column_rel_error']:.1e}" in report
    hf = next(p for p in m["points"] if p["axis"] == 0 and p["w_rad_s"] == 3000.0)
    assert f"{hf['mujoco_dB']:.2f} dB at 3000 rad/s (ours {hf['ours_dB']:.2f})" in report
    assert abs(hf["mujoco_dB"] - r["passive"]["plateau_dB"]) < 0.05  # on the plateau


def test_the_mujoco_claim_is_left_out_when_it_did_not_run(lighter_stators):
    """Without the check (--no-mujoco, or mujoco not installed) the report says nothing of MuJoCo."""
    out, r = lighter_stators
    assert r["mujoco"]["ran"] is False and r["mujoco"]["reason"]
    assert "MuJoCo" not in (out / "report.md").read_text()


def test_the_6x6_is_in_the_results_and_the_report(reproduced):
    out, r = reproduced
    six = r["transmissibility_6x6"]
    n = len(six["w_rad_s"])
    assert set(six["cases"]) == {"passive", "ladrc_100_100", "ladrc_500_100", "ladrc_500_500"}
    for c in six["cases"].values():
        assert np.asarray(c["cosim"]["real"]).shape == (n, 6, 6) == np.asarray(c["analytic"]["imag"]).shape
        assert np.asarray(c["singular_values_cosim"]).shape == (n, 6)
        assert c["agreement"]["max_element_rel_error"] < 1e-5  # co-simulated points on the analytic curves
    assert (out / "fig6x6.png").stat().st_size > 0
    report = (out / "report.md").read_text()
    assert "## The full 6 x 6 transmissibility" in report
    p = six["cases"]["passive"]["findings"]
    assert f"| {p['sigma_max_peak']['dB']:.2f} dB | {p['sigma_max_peak']['w_rad_s']:.1f} |" in report
    # sigma_1 bounds the x -> x element everywhere, so its peak is at least Fig. 6's
    assert p["sigma_over_x_dB"] >= 0.0


def test_a_lighter_stator_moves_the_6x6_numbers(reproduced, lighter_stators):
    (_, r0), (out1, r1) = reproduced, lighter_stators
    f0 = r0["transmissibility_6x6"]["cases"]["passive"]["findings"]["sigma_max_peak"]
    f1 = r1["transmissibility_6x6"]["cases"]["passive"]["findings"]["sigma_max_peak"]
    assert f1["w_rad_s"] != pytest.approx(f0["w_rad_s"], rel=1e-3) or f1["dB"] != pytest.approx(f0["dB"], abs=0.01)
    report1 = (out1 / "report.md").read_text()
    assert f"| {f1['dB']:.2f} dB | {f1['w_rad_s']:.1f} |" in report1
    assert f"| {f0['dB']:.2f} dB | {f0['w_rad_s']:.1f} |" not in report1
