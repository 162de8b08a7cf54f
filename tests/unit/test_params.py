"""Parameter objects refuse what is physically meaningless, naming the parameter."""
import numpy as np
import pytest

from stewart_model import Geometry, Legs, ParameterError, Payload, Platform
from stewart_model.calibrated import calibration_record


def test_round_trip_through_dict(platform):
    again = Platform.from_dict(platform.to_dict())
    assert again.to_dict() == platform.to_dict()


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(mass=-1.0), "payload.mass"),
        (dict(mass=float("nan")), "payload.mass"),
        (dict(inertia=np.diag([0.04, 0.04, -0.08])), "payload.inertia"),
        (dict(inertia=np.diag([0.01, 0.01, 0.08])), "payload.inertia"),  # triangle inequality
        (dict(inertia=np.array([[0.04, 0.01, 0], [0, 0.04, 0], [0, 0, 0.08]])), "payload.inertia"),  # asymmetric
        (dict(com=[0, 0, float("inf")]), "payload.com"),
    ],
    ids=["negative-mass", "nan-mass", "indefinite-inertia", "triangle", "asymmetric", "inf-com"],
)
def test_payload_refusals(kwargs, name):
    base = dict(mass=8.14, com=[0, 0, 0.1], inertia=np.diag([0.041, 0.044, 0.08]))
    base.update(kwargs)
    with pytest.raises(ParameterError) as e:
        Payload(**base)
    assert e.value.name == name
    assert name in str(e.value)


def test_singular_joint_layout_is_refused(platform):
    g = platform.geometry
    # all payload joints at the centre: H_p loses its rotational rows
    with pytest.raises(ParameterError, match="singular"):
        Geometry(g.base_joints, np.zeros((6, 3)), g.home_position)


def test_zero_length_leg_is_refused(platform):
    g = platform.geometry
    p = np.array(g.payload_joints)
    p[2] = g.base_joints[2] - g.home_position
    with pytest.raises(ParameterError, match="zero length"):
        Geometry(g.base_joints, p, g.home_position)


@pytest.mark.parametrize("field, value", [("stiffness", 0.0), ("damping", -1.0), ("upper_mass", -0.1)],
                         ids=["k0", "c-neg", "mu-neg"])
def test_leg_refusals(field, value):
    kw = dict(stiffness=4.8e4, damping=10.0, upper_mass=0.08, lower_mass=1.16, upper_com_distance=0.2,
              lower_com_distance=0.2, upper_inertia=[1e-5, 1e-3], lower_inertia=[1e-3, 1e-2])
    kw[field] = value
    with pytest.raises(ParameterError):
        Legs(**kw)


def test_calibration_record_has_provenance():
    rec = calibration_record()["calibration"]
    assert rec["script"] == "fmus/plant/calibrate.py"
    assert rec["targets"]["x_peaks_rad_s"] == [60.6, 116.0]
