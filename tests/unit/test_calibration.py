"""The shipped parameter set meets the Fig. 6 passive targets (the issue's tolerances)."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "fmus" / "plant"))
import calibrate  # noqa: E402


@pytest.fixture(scope="module")
def achieved(platform):
    return calibrate.describe(platform)


@pytest.mark.parametrize("i", [0, 1], ids=["peak1", "peak2"])
def test_resonance_peaks_within_half_a_percent(achieved, i):
    w = achieved["x_peaks_rad_s"][i]
    assert w == pytest.approx(calibrate.TARGET_PEAKS[i], rel=0.005)


def test_maximum_within_0p3_dB(achieved):
    assert achieved["x_max_dB"] == pytest.approx(calibrate.TARGET_MAX_DB, abs=0.3)


def test_the_targets_are_met_to_the_solvers_precision(achieved):
    """"met to rounding" (fmus/plant/README.md, calibrate.py): 1e-10 relative for the peaks and
    1e-10 dB for the maximum (measured 8.3e-13 relative and 2.3e-12 dB)."""
    for w, target in zip(achieved["x_peaks_rad_s"], calibrate.TARGET_PEAKS):
        assert abs(w / target - 1.0) < 1e-10, (w, target)
    assert abs(achieved["x_max_dB"] - calibrate.TARGET_MAX_DB) < 1e-10


def test_shipped_record_matches_a_fresh_evaluation(achieved):
    from stewart_model.calibrated import calibration_record

    shipped = calibration_record()["calibration"]["achieved"]
    assert shipped["x_peaks_rad_s"] == pytest.approx(achieved["x_peaks_rad_s"], rel=1e-9)
    assert [m["frequency_rad_s"] for m in shipped["modes"]] == pytest.approx(
        [m["frequency_rad_s"] for m in achieved["modes"]], rel=1e-9)


def test_geometry_is_what_the_script_builds(platform):
    from stewart_model.calibrated import calibration_record

    free = calibration_record()["calibration"]["free"]
    rebuilt = calibrate.build_platform(free["base_joint_radius_m"], free["com_height_m"], free["leg_damping_N_s_per_m"])
    np.testing.assert_allclose(rebuilt.geometry.base_joints, platform.geometry.base_joints, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(rebuilt.geometry.payload_joints, platform.geometry.payload_joints, rtol=1e-12, atol=1e-15)
