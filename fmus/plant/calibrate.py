"""Calibrate the joint geometry and leg damping to the paper's passive curve (Fig. 6).

Table 1 gives masses, inertias and the leg stiffness, but no joint geometry and no
damping. This script fixes what the paper's numbers suggest, solves for the rest so
that the passive transmissibility from base x-displacement to payload
x-displacement has

* its two resonance peaks at 60.6 rad/s and 116.0 rad/s, and
* a maximum of 24.6 dB,

and writes the result to ``stewart_model/data/calibrated.json``: the shipped
parameter set (the plant FMU's defaults, the SSP's ``.ssv``).

Fixed choices (the solution is not unique; these are the assumptions):

* Leg length at home 0.40 m: a uniform rod with the mover's (stator's) mass and
  transverse inertia is sqrt(12 I / m) = 0.395 m (0.399 m) long, so each VCM body
  spans about the whole leg.
* Centres of mass of mover and stator half that rod length from their joints
  (0.198 m and 0.200 m).
* Payload joint radius 0.140 m: the rim of a uniform disc with the payload's mass
  and polar inertia, sqrt(2 * 0.08 / 8.14).
* Joints in pairs 25 deg apart on both circles (61 mm between joint centres on the
  payload, room for the joint hardware), three-fold symmetric layout. The pair
  angle is the one choice made with the targets in view: at 20 deg the second
  peak cannot come below 116.13 rad/s for any base radius and centre-of-mass
  height that put the first at 60.6 rad/s (``--alternatives`` shows it); at 25 deg
  all three targets are met to 1e-10 (tests/unit/test_calibration.py).
* Equal damping in all legs; gravity zero; springs unloaded at home.

Free: base joint radius, payload centre-of-mass height above the payload joint
plane, leg damping. Three targets, three unknowns.

Run ``python fmus/plant/calibrate.py`` to regenerate the JSON, ``--check`` to verify
the shipped file reproduces the targets, ``--alternatives`` to show how the
calibrated values move when the fixed pair angle is changed.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares, minimize_scalar

from stewart_model import Dynamics, Geometry, Legs, Payload, Platform
from stewart_model.calibrated import DATA_FILE
from stewart_model.linearize import base_frequency_response, linearize, modes

TARGET_PEAKS = (60.6, 116.0)  # rad/s, Fig. 6 blue curve
TARGET_MAX_DB = 24.6
LEG_LENGTH = 0.40
PAYLOAD_RADIUS = math.sqrt(2 * 0.08 / 8.14)
PAIR_ANGLE_DEG = 25.0


def build_platform(base_radius: float, com_height: float, damping: float,
                   pair_angle_deg: float = PAIR_ANGLE_DEG) -> Platform:
    """Platform with the fixed choices above and the three free parameters."""
    a = math.radians(pair_angle_deg)
    probe = Geometry.symmetric(base_radius, PAYLOAD_RADIUS, a, a, 1.0)
    dxy = (probe.payload_joints - probe.base_joints)[0, :2]
    height = math.sqrt(LEG_LENGTH**2 - float(dxy @ dxy))
    geometry = Geometry.symmetric(base_radius, PAYLOAD_RADIUS, a, a, height)
    return Platform(geometry, Payload.from_paper(com_height), Legs.from_paper(damping=damping))


def x_transmissibility_peaks(platform: Platform, w_min=1.0, w_max=1000.0, n=3000):
    """The two highest local maxima of |T_xx| and the overall maximum [dB].

    Returns
    -------
    (w1, w2), max_dB : the peak frequencies [rad/s] in ascending order and the
    largest magnitude.
    """
    lin = linearize(Dynamics(platform))

    def mag(w):
        return float(np.abs(base_frequency_response(lin, [w], 0)[0, 0]))

    w = np.geomspace(w_min, w_max, n)
    m = np.abs(base_frequency_response(lin, w, 0)[0])
    idx = [i for i in range(1, n - 1) if m[i] > m[i - 1] and m[i] >= m[i + 1]]
    idx = sorted(idx, key=lambda i: -m[i])[:2]
    peaks = []
    for i in idx:
        r = minimize_scalar(lambda x: -mag(x), bounds=(w[i - 1], w[i + 1]), method="bounded",
                            options={"xatol": 1e-9 * w[i]})
        peaks.append((float(r.x), -float(r.fun)))
    peaks.sort()
    if len(peaks) < 2:
        return (peaks[0][0], float("nan")), 20 * math.log10(peaks[0][1])
    return (peaks[0][0], peaks[1][0]), 20 * math.log10(max(p[1] for p in peaks))


def residuals(z, pair_angle_deg=PAIR_ANGLE_DEG):
    rb, zc, logc = z
    (w1, w2), mdb = x_transmissibility_peaks(build_platform(rb, zc, math.exp(logc), pair_angle_deg))
    return [w1 / TARGET_PEAKS[0] - 1.0, w2 / TARGET_PEAKS[1] - 1.0, (mdb - TARGET_MAX_DB) / 20.0]


def calibrate(pair_angle_deg=PAIR_ANGLE_DEG, start=(0.30, 0.17, math.log(40.0))):
    """Solve the three targets for (base radius, CoM height, damping)."""
    sol = least_squares(residuals, start, args=(pair_angle_deg,), x_scale=(0.05, 0.05, 1.0),
                        bounds=([0.05, -0.3, math.log(0.01)], [1.0, 1.0, math.log(1e4)]),
                        xtol=1e-14, ftol=1e-14, gtol=1e-14)
    rb, zc, logc = sol.x
    return build_platform(rb, zc, math.exp(logc), pair_angle_deg), sol


def describe(platform: Platform) -> dict:
    (w1, w2), mdb = x_transmissibility_peaks(platform)
    lin = linearize(Dynamics(platform))
    return {
        "x_peaks_rad_s": [w1, w2],
        "x_max_dB": mdb,
        "modes": [
            {"frequency_rad_s": m.frequency, "damping_ratio": m.damping_ratio, "label": m.label}
            for m in modes(lin)
        ],
    }


def record(platform: Platform, pair_angle_deg=PAIR_ANGLE_DEG) -> dict:
    g = platform.geometry
    return {
        "platform": platform.to_dict(),
        "calibration": {
            "script": "fmus/plant/calibrate.py",
            "targets": {"x_peaks_rad_s": list(TARGET_PEAKS), "x_max_dB": TARGET_MAX_DB,
                        "source": "paper Fig. 6, blue (open-loop) curve; text of section 4.1"},
            "fixed": {
                "leg_length_m": LEG_LENGTH,
                "payload_joint_radius_m": PAYLOAD_RADIUS,
                "pair_angle_deg": pair_angle_deg,
                "upper_com_distance_m": platform.legs.upper_com_distance,
                "lower_com_distance_m": platform.legs.lower_com_distance,
            },
            "free": {
                "base_joint_radius_m": float(np.hypot(*g.base_joints[0, :2])),
                "com_height_m": float(platform.payload.com[2]),
                "leg_damping_N_s_per_m": float(platform.legs.damping[0]),
                "height_m": float(g.home_position[2]),
            },
            "achieved": describe(platform),
        },
    }


def check(tol_peak=0.005, tol_db=0.3) -> list[str]:
    """Problems with the shipped file (empty if it meets the targets)."""
    from stewart_model.calibrated import load_calibrated

    d = describe(load_calibrated())
    problems = []
    for w, t in zip(d["x_peaks_rad_s"], TARGET_PEAKS):
        if abs(w / t - 1) > tol_peak:
            problems.append(f"peak {w:.3f} rad/s is more than {tol_peak:.1%} from {t}")
    if abs(d["x_max_dB"] - TARGET_MAX_DB) > tol_db:
        problems.append(f"maximum {d['x_max_dB']:.3f} dB is more than {tol_db} dB from {TARGET_MAX_DB}")
    return problems


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="verify the shipped calibrated.json")
    ap.add_argument("--alternatives", action="store_true", help="recalibrate for other pair angles")
    ap.add_argument("--out", type=Path, default=DATA_FILE, help="output JSON (default: the shipped file)")
    args = ap.parse_args(argv)
    if args.check:
        problems = check()
        print("calibration OK" if not problems else "\n".join(problems))
        return 1 if problems else 0
    if args.alternatives:
        for a in (15.0, 20.0, 25.0):
            p, sol = calibrate(a)
            r = record(p, a)["calibration"]
            ach = r["achieved"]
            print(f"pair angle {a:4.1f} deg: base radius {r['free']['base_joint_radius_m']:.4f} m, "
                  f"CoM height {r['free']['com_height_m']:.4f} m, damping {r['free']['leg_damping_N_s_per_m']:.3f} N s/m; "
                  f"peaks {ach['x_peaks_rad_s'][0]:.3f}, {ach['x_peaks_rad_s'][1]:.3f} rad/s, max {ach['x_max_dB']:.3f} dB; "
                  f"modes " + ", ".join(f"{m['frequency_rad_s']:.1f}" for m in ach["modes"]))
        return 0
    platform, sol = calibrate()
    rec = record(platform)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(rec, f, indent=2)
        f.write("\n")
    a = rec["calibration"]["achieved"]
    print(f"wrote {args.out}")
    print(f"free: {json.dumps(rec['calibration']['free'])}")
    print(f"peaks {a['x_peaks_rad_s'][0]:.4f}, {a['x_peaks_rad_s'][1]:.4f} rad/s; max {a['x_max_dB']:.4f} dB")
    for m in a["modes"]:
        print(f"  mode {m['frequency_rad_s']:9.3f} rad/s  zeta {m['damping_ratio']:.5f}  {m['label']}")
    return 0 if sol.success else 1


if __name__ == "__main__":
    sys.exit(main())
