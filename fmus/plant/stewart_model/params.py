"""Frozen parameter objects of the Stewart platform: geometry, payload, legs.

All quantities are SI. Frames (see ``fmus/INTERFACE.md``):

* ``O``  inertial frame; it coincides with the base frame ``B`` at its home pose.
* ``B``  base frame; base joints ``b_i`` are given in ``B``.
* ``P``  payload frame; payload joints ``p_i`` and the payload centre of mass are
  given in ``P``. At the home pose ``P`` is translated by ``home_position`` from
  ``O`` and not rotated.

References
----------
.. [1] The paper in ``shared/paper``: eqs. 1-15 and Table 1.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

__all__ = [
    "ParameterError",
    "Geometry",
    "Payload",
    "Legs",
    "Platform",
]


class ParameterError(ValueError):
    """A parameter is outside its valid range.

    Carries the parameter ``name``, the offending ``value`` and a text saying
    what the valid range is, so that FMU adapters can log all three.
    """

    def __init__(self, name: str, value, valid: str):
        if isinstance(value, np.ndarray):
            value = value.tolist()
        elif isinstance(value, np.generic):
            value = value.item()
        self.name = name
        self.value = value
        self.valid = valid
        super().__init__(f"parameter {name} = {value!r} is invalid: {valid}")


def _frozen_array(value, shape, name) -> np.ndarray:
    a = np.array(value, dtype=float)
    if a.shape != shape:
        raise ParameterError(name, a.tolist(), f"expected an array of shape {shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(name, a.tolist(), "every entry must be finite")
    a.setflags(write=False)
    return a


def _finite_positive(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ParameterError(name, value, "must be finite and > 0")
    return v


def _finite_nonnegative(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0:
        raise ParameterError(name, value, "must be finite and >= 0")
    return v


@dataclass(frozen=True)
class Geometry:
    """Joint layout of a general 6-6 Stewart platform.

    Parameters
    ----------
    base_joints : (6, 3) array_like
        Base joint centres ``b_i`` in frame B [m].
    payload_joints : (6, 3) array_like
        Payload joint centres ``p_i`` in frame P [m].
    home_position : (3,) array_like
        Position of P's origin in O at the home pose [m]; P is not rotated at home.

    Leg ``i`` runs from ``b_i`` to ``p_i``.
    """

    base_joints: np.ndarray
    payload_joints: np.ndarray
    home_position: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "base_joints", _frozen_array(self.base_joints, (6, 3), "geometry.base_joint"))
        object.__setattr__(
            self, "payload_joints", _frozen_array(self.payload_joints, (6, 3), "geometry.payload_joint")
        )
        object.__setattr__(self, "home_position", _frozen_array(self.home_position, (3,), "geometry.home_position"))
        legs = self.home_position + self.payload_joints - self.base_joints
        lengths = np.sqrt(np.sum(legs * legs, axis=1))
        for i, li in enumerate(lengths):
            if li < 1e-6:
                raise ParameterError(
                    f"geometry.payload_joint[{i + 1}]",
                    self.payload_joints[i].tolist(),
                    f"leg {i + 1} has zero length at the home pose (geometry.base_joint[{i + 1}] and "
                    f"geometry.payload_joint[{i + 1}] meet); joints must be distinct",
                )
        # H_p at home must be invertible (eq. 5): otherwise the platform is singular.
        n = legs / lengths[:, None]
        Hp = np.vstack([n.T, np.cross(self.payload_joints, n).T])
        sv = np.linalg.svd(Hp, compute_uv=False)
        if sv[-1] < 1e-9 * max(sv[0], 1e-300):
            raise ParameterError(
                "geometry.payload_joint",
                self.payload_joints.tolist(),
                f"the joint layout (geometry.base_joint, geometry.payload_joint, geometry.home_position) makes H_p "
                f"singular at the home pose (condition number {sv[0] / max(sv[-1], 1e-300):.3g}); "
                "move the joints so that the six legs constrain all six axes",
            )

    @classmethod
    def symmetric(
        cls,
        base_radius: float,
        payload_radius: float,
        base_pair_angle: float,
        payload_pair_angle: float,
        height: float,
    ) -> "Geometry":
        """Three-fold symmetric layout, joints grouped in pairs.

        Parameters
        ----------
        base_radius, payload_radius : float
            Radii of the base and payload joint circles [m].
        base_pair_angle, payload_pair_angle : float
            Angle between the two joints of a pair on each circle [rad].
        height : float
            Height of the payload joint plane above the base joint plane [m].

        Notes
        -----
        Base pairs are centred at 0, 120 and 240 deg about z, payload pairs at 60,
        180 and 300 deg. Leg ``2k+1`` runs from the base joint at ``120k + a_b/2``
        to the payload joint at ``120k + 60 - a_p/2``; leg ``2k+2`` from
        ``120(k+1) - a_b/2`` to ``120k + 60 + a_p/2``. Both joint planes lie at
        z = 0 of their frames, so P's origin is the centre of the payload joint
        circle.

        Examples
        --------
        >>> g = Geometry.symmetric(0.15, 0.12, np.radians(20), np.radians(20), 0.35)
        >>> g.base_joints.shape
        (6, 3)
        """
        rb = _finite_positive("base_radius", base_radius)
        rp = _finite_positive("payload_radius", payload_radius)
        h = _finite_positive("height", height)
        ab = float(base_pair_angle)
        ap = float(payload_pair_angle)
        b = np.zeros((6, 3))
        p = np.zeros((6, 3))
        for k in range(3):
            c = math.radians(120.0 * k)
            cb_next = math.radians(120.0 * (k + 1))
            cp = math.radians(120.0 * k + 60.0)
            angles_b = (c + ab / 2, cb_next - ab / 2)
            angles_p = (cp - ap / 2, cp + ap / 2)
            for j in range(2):
                i = 2 * k + j
                b[i] = (rb * math.cos(angles_b[j]), rb * math.sin(angles_b[j]), 0.0)
                p[i] = (rp * math.cos(angles_p[j]), rp * math.sin(angles_p[j]), 0.0)
        return cls(base_joints=b, payload_joints=p, home_position=np.array([0.0, 0.0, h]))

    def home_lengths(self) -> np.ndarray:
        """Leg lengths at the home pose [m]."""
        legs = self.home_position + self.payload_joints - self.base_joints
        return np.sqrt(np.sum(legs * legs, axis=1))


@dataclass(frozen=True)
class Payload:
    """Rigid payload carried by frame P (Table 1).

    Parameters
    ----------
    mass : float
        Total payload mass M_p [kg].
    com : (3,) array_like
        Centre of mass r_0 in P [m] (eq. 8).
    inertia : (3, 3) array_like
        Inertia tensor about the centre of mass, in P axes [kg m^2]; symmetric
        positive definite and satisfying the triangle inequalities.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "mass", _finite_positive("payload.mass", self.mass))
        object.__setattr__(self, "com", _frozen_array(self.com, (3,), "payload.com"))
        I = _frozen_array(self.inertia, (3, 3), "payload.inertia")
        if np.max(np.abs(I - I.T)) > 1e-12 * max(np.max(np.abs(I)), 1e-300):
            raise ParameterError("payload.inertia", I.tolist(), "must be symmetric")
        eig = np.linalg.eigvalsh(I)
        if eig[0] <= 0.0:
            raise ParameterError("payload.inertia", I.tolist(), "must be positive definite (all principal moments > 0)")
        s = np.sort(eig)
        if s[2] > s[0] + s[1] + 1e-12 * s[2]:
            raise ParameterError(
                "payload.inertia", I.tolist(), "principal moments must satisfy the triangle inequality I3 <= I1 + I2"
            )
        object.__setattr__(self, "inertia", I)

    @classmethod
    def from_paper(cls, com_height: float = 0.0) -> "Payload":
        """Table 1: 8.14 kg, diag(4.1, 4.4, 8) x 1e-2 kg m^2; the paper gives no
        centre-of-mass offset, so it is a parameter (height above P's origin [m])."""
        return cls(mass=8.14, com=np.array([0.0, 0.0, com_height]), inertia=np.diag([4.1e-2, 4.4e-2, 8.0e-2]))

    def scaled(self, mass_scale: float = 1.0, inertia_scale: float = 1.0) -> "Payload":
        """Copy with mass and inertia multiplied (the paper's Fig. 9 model error)."""
        return replace(
            self,
            mass=self.mass * _finite_positive("mass_scale", mass_scale),
            inertia=np.asarray(self.inertia) * _finite_positive("inertia_scale", inertia_scale),
        )


@dataclass(frozen=True)
class Legs:
    """Six identical two-body legs with spring, damper and voice-coil motor.

    Each leg is a lower body (VCM stator, hinged at the base joint) and an upper
    body (VCM mover, hinged at the payload joint), both axisymmetric and lying on
    the line between the joints; they slide along that line. The diaphragm
    spring and the damper act between them (eq. 6).

    Parameters
    ----------
    stiffness, damping : float or (6,) array_like
        Leg stiffness k_i [N/m] and damping c_i [N s/m].
    free_length : (6,) array_like or None
        Spring free length l_0,i [m]; ``None`` means the home leg lengths
        (unloaded at home), resolved by :class:`Platform`.
    upper_mass, lower_mass : float
        Masses of the upper (mover) and lower (stator) bodies [kg].
    upper_com_distance : float
        Distance from the payload joint to the upper body's centre of mass [m].
    lower_com_distance : float
        Distance from the base joint to the lower body's centre of mass [m].
    upper_inertia, lower_inertia : (2,) array_like
        (axial, transverse) moments of inertia about each body's centre of mass [kg m^2].
    """

    stiffness: np.ndarray
    damping: np.ndarray
    upper_mass: float
    lower_mass: float
    upper_com_distance: float
    lower_com_distance: float
    upper_inertia: np.ndarray
    lower_inertia: np.ndarray
    free_length: np.ndarray | None = None

    def __post_init__(self):
        k = np.broadcast_to(np.asarray(self.stiffness, dtype=float), (6,)).copy()
        c = np.broadcast_to(np.asarray(self.damping, dtype=float), (6,)).copy()
        for i in range(6):
            _finite_positive(f"leg.stiffness[{i + 1}]", k[i])
            _finite_nonnegative(f"leg.damping[{i + 1}]", c[i])
        k.setflags(write=False)
        c.setflags(write=False)
        object.__setattr__(self, "stiffness", k)
        object.__setattr__(self, "damping", c)
        object.__setattr__(self, "upper_mass", _finite_nonnegative("leg.upper.mass", self.upper_mass))
        object.__setattr__(self, "lower_mass", _finite_nonnegative("leg.lower.mass", self.lower_mass))
        object.__setattr__(
            self, "upper_com_distance", _finite_nonnegative("leg.upper.com_distance", self.upper_com_distance)
        )
        object.__setattr__(
            self, "lower_com_distance", _finite_nonnegative("leg.lower.com_distance", self.lower_com_distance)
        )
        for nm, attr in (("leg.upper.inertia", "upper_inertia"), ("leg.lower.inertia", "lower_inertia")):
            a = _frozen_array(getattr(self, attr), (2,), nm)
            if np.any(a < 0):
                raise ParameterError(nm, a.tolist(), "moments of inertia must be >= 0")
            object.__setattr__(self, attr, a)
        if self.free_length is not None:
            l0 = _frozen_array(self.free_length, (6,), "leg.free_length")
            for i in range(6):
                _finite_positive(f"leg.free_length[{i + 1}]", l0[i])
            object.__setattr__(self, "free_length", l0)

    @classmethod
    def from_paper(
        cls,
        damping: float,
        upper_com_distance: float | None = None,
        lower_com_distance: float | None = None,
    ) -> "Legs":
        """Table 1 masses, inertias and stiffness; damping is not in the paper.

        The centre-of-mass distances default to half the length of the uniform
        rod that has each body's mass and transverse inertia (L = sqrt(12 I / m)):
        0.198 m for the mover and 0.200 m for the stator.
        """
        mu, md = 0.0793, 1.16
        Iu = np.array([1.895e-5, 103e-5])
        Id = np.array([9.63e-4, 154e-4])
        if upper_com_distance is None:
            upper_com_distance = 0.5 * math.sqrt(12.0 * Iu[1] / mu)
        if lower_com_distance is None:
            lower_com_distance = 0.5 * math.sqrt(12.0 * Id[1] / md)
        return cls(
            stiffness=np.full(6, 4.8e4),
            damping=np.full(6, float(damping)),
            upper_mass=mu,
            lower_mass=md,
            upper_com_distance=upper_com_distance,
            lower_com_distance=lower_com_distance,
            upper_inertia=Iu,
            lower_inertia=Id,
        )


@dataclass(frozen=True)
class Platform:
    """Everything the plant needs: geometry, payload, legs and gravity.

    Parameters
    ----------
    geometry : Geometry
    payload : Payload
    legs : Legs
    gravity : (3,) array_like
        Gravitational acceleration in O [m/s^2]; default zero (in orbit).
    """

    geometry: Geometry
    payload: Payload
    legs: Legs
    gravity: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        object.__setattr__(self, "gravity", _frozen_array(self.gravity, (3,), "gravity"))
        if self.legs.free_length is None:
            object.__setattr__(self, "legs", replace(self.legs, free_length=self.geometry.home_lengths()))
        lengths = self.geometry.home_lengths()
        for name, d in (("leg.upper.com_distance", self.legs.upper_com_distance),
                        ("leg.lower.com_distance", self.legs.lower_com_distance)):
            if d > 2.0 * lengths.max():
                raise ParameterError(name, d, f"must not exceed twice the longest home leg ({2 * lengths.max():.4g} m)")

    @classmethod
    def from_calibration(cls) -> "Platform":
        """The shipped parameter set: Table 1 plus the calibrated geometry and damping.

        Produced by ``fmus/plant/calibrate.py`` into ``stewart_model/data/calibrated.json``.
        """
        from .calibrated import load_calibrated

        return load_calibrated()

    def with_payload_scale(self, mass_scale: float = 1.0, inertia_scale: float = 1.0) -> "Platform":
        """Copy with the payload's mass and inertia scaled (model error studies)."""
        return replace(self, payload=self.payload.scaled(mass_scale, inertia_scale))

    def with_massless_legs(self) -> "Platform":
        """Copy whose legs have no mass and no inertia (springs and dampers only).

        The textbook isolator: the payload alone carries inertia, so base motion reaches
        it through the springs and dampers only and the transmissibility keeps falling
        above the modes (20 dB per decade above ``k/c``, where the dampers carry it).
        Comparing it with the platform itself shows what the legs' inertia does
        (``stewart_cosim.experiments.passive``).
        """
        z = np.zeros(2)
        legs = replace(self.legs, upper_mass=0.0, lower_mass=0.0, upper_inertia=z, lower_inertia=z)
        return replace(self, legs=legs)

    def to_dict(self) -> dict:
        """Every parameter as plain JSON-able values (SI units), keyed as in INTERFACE.md."""
        g, pl, lg = self.geometry, self.payload, self.legs
        return {
            "geometry": {
                "base_joint": g.base_joints.tolist(),
                "payload_joint": g.payload_joints.tolist(),
                "home_position": g.home_position.tolist(),
            },
            "payload": {"mass": pl.mass, "com": pl.com.tolist(), "inertia": pl.inertia.tolist()},
            "leg": {
                "stiffness": lg.stiffness.tolist(),
                "damping": lg.damping.tolist(),
                "free_length": lg.free_length.tolist(),
                "upper": {
                    "mass": lg.upper_mass,
                    "com_distance": lg.upper_com_distance,
                    "inertia_axial": float(lg.upper_inertia[0]),
                    "inertia_transverse": float(lg.upper_inertia[1]),
                },
                "lower": {
                    "mass": lg.lower_mass,
                    "com_distance": lg.lower_com_distance,
                    "inertia_axial": float(lg.lower_inertia[0]),
                    "inertia_transverse": float(lg.lower_inertia[1]),
                },
            },
            "gravity": self.gravity.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Platform":
        """Inverse of :meth:`to_dict`."""
        g, pl, lg = d["geometry"], d["payload"], d["leg"]
        return cls(
            geometry=Geometry(g["base_joint"], g["payload_joint"], g["home_position"]),
            payload=Payload(pl["mass"], pl["com"], pl["inertia"]),
            legs=Legs(
                stiffness=lg["stiffness"],
                damping=lg["damping"],
                free_length=lg.get("free_length"),
                upper_mass=lg["upper"]["mass"],
                lower_mass=lg["lower"]["mass"],
                upper_com_distance=lg["upper"]["com_distance"],
                lower_com_distance=lg["lower"]["com_distance"],
                upper_inertia=[lg["upper"]["inertia_axial"], lg["upper"]["inertia_transverse"]],
                lower_inertia=[lg["lower"]["inertia_axial"], lg["lower"]["inertia_transverse"]],
            ),
            gravity=d.get("gravity", [0.0, 0.0, 0.0]),
        )
