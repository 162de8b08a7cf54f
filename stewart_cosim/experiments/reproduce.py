"""``stewart-cosim reproduce``: the paper's Figs. 6-9 through the co-simulation, with a report.

Every number comes from co-simulating the FMUs of an SSP system through our
master (stepped sines, time-domain runs), checked against the analytic discrete
loop (:mod:`stewart_cosim.experiments.analytic`). Independent runs go to Dask workers.
Written to ``DIR``: ``report.md`` (the claim table, figures, tables),
``results.json`` (every number), ``fig6.png`` ... ``fig9.png``, ``timing.json``.
"""
from __future__ import annotations

import json
import logging
import math
import platform as _platform
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np

from cosim import __version__
from cosim.analysis.frequency import FRFPoint, _SineJob, parallel_map
from cosim.analysis.metrics import fit_sine, peak, settling_time
from stewart_cosim.tree import FROM_CLONE, TREE_ROOT
from stewart_cosim.experiments.analytic import AnalyticSystem
from stewart_cosim.experiments.passive import passive_facts
from stewart_cosim.experiments.paper import BASE_X, COMMANDS, FIG6, FIG7, FIG8, FIG8_EDGES, FIG8_FINE_STEP, FIG8_FINE_STOP, FIG9, FORCES, \
    PAYLOAD_X, TUNINGS, Curve, fig6_frequencies

__all__ = ["reproduce", "Settings"]

log = logging.getLogger(__name__)

U_MAX = 50.0


@dataclass
class Settings:
    """What a reproduction runs."""

    points: int = 31  #: stepped-sine frequencies per curve, 1-1000 rad/s
    amplitude: float = 1e-5  #: stepped-sine base amplitude [m] (small: no saturation)
    cluster: Any = "local"  #: see cosim.analysis.frequency.parallel_map; None for serial
    nonlinear_check: bool = True  #: rerun the closed-loop Figs. 7 and 8 with the nonlinear plant
    progress: bool = True
    #: seconds spent before :func:`reproduce` was called (e.g. building the FMUs), for the timing table
    prelude_timing: Dict[str, float] = field(default_factory=dict)
    #: ``{"plant.NAME": value}`` (plant parameters, or the controller's ``controller.model.*``)
    #: applied to every run after the paper's parameter sets; the analytic predictions and the
    #: report's numbers use the plant and controller model they give
    start_values: Dict[str, Any] = field(default_factory=dict)
    #: run the independent MuJoCo transmissibility check (where ``mujoco`` imports; else the report leaves it out)
    mujoco: bool = True
    #: co-simulate the full 6 x 6 transmissibility (six multisine runs per curve of Fig. 6)
    six_by_six: bool = True


#: the only start values a reproduction takes: the plant's parameters and the controller's
#: model of it (the tunings, excitations and model errors are the paper's)
START_VALUE_PREFIXES = ("plant.", "controller.model.")


# --------------------------------------------------------------------------- tasks (run on workers)
@dataclass(frozen=True)
class _Task:
    kind: str  # "sine", "time", "mujoco" or "multisine" (a column of the 6 x 6)
    key: Tuple
    ssp: str
    parameter_sets: Tuple[str, ...]
    start_values: Mapping[str, Any]
    w: float = 0.0
    amplitude: float = 0.0
    stop_time: float = 0.0
    output: Tuple[str, ...] = ()
    step_size: Optional[float] = None
    axis: int = 0  #: the MuJoCo check's base axis
    platform: Any = None  #: the MuJoCo check's platform


def _run(task: _Task):
    t0 = time.perf_counter()
    if task.kind == "mujoco":
        from stewart_cosim.independent.transmissibility import compare, mujoco_transmissibility

        point = mujoco_transmissibility(task.platform, task.axis, task.w)
        return task.key, compare(task.platform, point), time.perf_counter() - t0
    if task.kind == "multisine":
        from stewart_cosim.experiments.six_axis import cosim_column

        w, col, coh = cosim_column(task.ssp, task.axis, task.parameter_sets, task.start_values)
        return task.key, {"w": w, "column": col, "min_coherence": coh}, time.perf_counter() - t0
    if task.kind == "sine":
        job = _SineJob(task.ssp, BASE_X, PAYLOAD_X, "excitation", task.amplitude, 1, list(task.parameter_sets),
                       dict(task.start_values), None, None, 2, 2e-5, 60.0)
        return task.key, job(task.w), time.perf_counter() - t0
    from cosim.master.simulation import Simulation

    with Simulation(task.ssp, parameter_set=list(task.parameter_sets), start_values=dict(task.start_values),
                    output=list(task.output), step_size=task.step_size) as sim:
        sim.step_until(task.stop_time)
        res = sim.result
    return task.key, {n: np.asarray(res[n]) for n in res.dtype.names}, time.perf_counter() - t0


def _label(task: _Task) -> str:
    """A task's name in messages: ``fig6 passive 3 (w = 10 rad/s)``, ``fig8 closed``."""
    return " ".join(str(k) for k in task.key) + (f" (w = {task.w:g} rad/s)" if task.kind in ("sine", "mujoco") else "")


# --------------------------------------------------------------------------- helpers
def _db(x):
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(x))


def _git_commit() -> Optional[str]:
    """The clone's commit (``+changes`` if its work tree differs), ``"unknown"`` if git cannot tell, or
    ``None`` for an installed package.

    git runs only in a clone (:data:`stewart_cosim.tree.FROM_CLONE`): an installed package's tree may lie inside
    some other repository (a virtual environment in a project folder), whose commit says nothing of ours.
    """
    if not FROM_CLONE:
        return None
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=TREE_ROOT, capture_output=True, text=True)
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=TREE_ROOT, capture_output=True, text=True)
        return out.stdout.strip() + ("+changes" if dirty.stdout.strip() else "") if out.returncode == 0 else "unknown"
    except OSError:
        return "unknown"


def _code_label(commit: Optional[str], version: str = __version__) -> str:
    """Which code produced a result, for reports: the version, and the commit when run from a clone."""
    if commit is None:
        return f"stewart-cosim {version} (installed package, no git commit)"
    return f"stewart-cosim {version}, commit `{commit}`"


def _refined_peaks(loop, w_dense, T):
    """Local maxima of |T| refined by a bounded scalar search on the analytic loop."""
    from scipy.optimize import minimize_scalar

    m = np.abs(T)
    out = []
    for i in range(1, len(w_dense) - 1):
        if m[i] > m[i - 1] and m[i] >= m[i + 1]:
            r = minimize_scalar(lambda x: -abs(loop.base_response([x])[0, 0]), bounds=(w_dense[i - 1], w_dense[i + 1]),
                                method="bounded", options={"xatol": 1e-6 * w_dense[i]})
            out.append({"w_rad_s": float(r.x), "mag_dB": float(20 * math.log10(-r.fun))})
    return out


def _agreement(ours, paper, close=1.25):
    """"yes" within a factor ``close``, "partly" within the same order of magnitude, else "no"."""
    r = ours / paper
    if 1 / close <= r <= close:
        return "yes"
    return "partly" if 0.1 <= r <= 10 else "no"


def _local_peaks(w, mag):
    return [(float(w[i]), float(mag[i])) for i in range(1, len(w) - 1) if mag[i] > mag[i - 1] and mag[i] >= mag[i + 1]]


# --------------------------------------------------------------------------- the reproduction
def reproduce(out_dir, ssp=None, settings: Optional[Settings] = None) -> dict:
    """Run every experiment and write the report; return the results dictionary.

    Parameters
    ----------
    out_dir : path
        Output folder (created).
    ssp : path, optional
        The system (default: the default system, built and packed into ``stewart-build/``).
    settings : Settings, optional
    """
    from stewart_cosim.system import default_ssp

    s = settings or Settings()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    timing: Dict[str, float] = dict(s.prelude_timing)
    t_all = time.perf_counter() - sum(s.prelude_timing.values())

    bad = sorted(n for n in s.start_values if not n.startswith(START_VALUE_PREFIXES))
    if bad:
        raise ValueError(f"reproduce takes start values of the plant and of the controller's model only "
                         f"({', '.join(p + '*' for p in START_VALUE_PREFIXES)}), not {', '.join(bad)}: the "
                         "tunings, excitations and model errors are the paper's parameter sets")
    if ssp is None:
        t = time.perf_counter()
        ssp = default_ssp()
        timing["build and pack FMUs"] = time.perf_counter() - t
    ssp = str(ssp)
    common = dict(s.start_values)

    # ---------------- analytic predictions (cheap, serial)
    t = time.perf_counter()
    plant, model, models_from = _system_models(ssp, common)
    analytic = AnalyticSystem(plant, model=model)
    w_dense = np.geomspace(1.0, 1000.0, 400)
    dense = {}
    loops = {}
    for c in FIG6 + FIG9:
        L = analytic.loop(c.controller, mass_scale=c.mass_scale, inertia_scale=c.inertia_scale)
        loops[c.name] = L
        dense[c.name] = L.base_response(w_dense)[0] if L.stable else None
    boundary = _stability_boundary(analytic)
    cont_x5 = analytic.continuous_poles(FIG9[2].controller, mass_scale=5.0, inertia_scale=5.0)
    continuous_hf = {c.name: analytic.continuous_base_response(c.controller, w_dense[w_dense >= 300])[0] for c in FIG6}
    jacobi = {n: analytic.loop(c.controller, scheme="jacobi").spectral_radius for n, c in
              ((c.name, c) for c in FIG6 if c.controller is not None)}
    timing["analytic loops and stability boundary"] = time.perf_counter() - t

    # ---------------- the co-simulations
    w = fig6_frequencies(s.points)
    tasks: List[_Task] = []
    for c in FIG6:
        tasks += [_Task("sine", ("fig6", c.name, i), ssp, c.parameter_sets, common, float(x), s.amplitude)
                  for i, x in enumerate(w)]
    for c in FIG9[1:]:
        if loops[c.name].stable:
            tasks += [_Task("sine", ("fig9", c.name, i), ssp, c.parameter_sets, common, float(x), s.amplitude)
                      for i, x in enumerate(w)]
    out_vars = (BASE_X, PAYLOAD_X) + tuple(FORCES) + tuple(COMMANDS)
    for fig, runs in (("fig7", FIG7), ("fig8", FIG8)):
        for case, r in runs.items():
            tasks.append(_Task("time", (fig, case), ssp, r.parameter_sets, {**common, **r.start_values},
                               stop_time=r.stop_time, output=out_vars))
    for E in FIG8_EDGES:
        for case, r in FIG8.items():
            tasks.append(_Task("time", ("fig8_edge", case, E), ssp, r.parameter_sets,
                               {**common, "excitation.pulse.edge": E, "controller.sample_period": FIG8_FINE_STEP},
                               stop_time=FIG8_FINE_STOP[case], output=out_vars, step_size=FIG8_FINE_STEP))
    # Fig. 9, x5: does the co-simulation agree that it is unstable? A short shock run.
    tasks.append(_Task("time", ("fig9_run", "x5"), ssp, ("ladrc_500_500", "model_x5", "shock"), common,
                       stop_time=0.6, output=out_vars))
    tasks.append(_Task("time", ("fig9_run", "x0.2"), ssp, ("ladrc_500_500", "model_x0.2", "shock"), common,
                       stop_time=0.6, output=out_vars))
    if s.nonlinear_check:
        for fig, runs in (("fig7", FIG7), ("fig8", FIG8)):
            r = runs["closed"]
            tasks.append(_Task("time", (fig + "_nonlinear", "closed"), ssp, r.parameter_sets,
                               {**common, "plant.solver.mode": "nonlinear"},
                               stop_time=r.stop_time if fig == "fig8" else 1.0,
                               output=out_vars))
    mujoco_ran = s.mujoco and _mujoco_available()
    if mujoco_ran:
        from stewart_cosim.independent.transmissibility import FREQUENCIES

        tasks += [_Task("mujoco", ("mujoco", axis, i), ssp, (), {}, float(x), axis=axis, platform=plant)
                  for axis in MUJOCO_AXES for i, x in enumerate(FREQUENCIES)]

    if s.six_by_six:
        tasks += [_Task("multisine", ("t6x6", c.name, axis), ssp, c.parameter_sets, common, axis=axis)
                  for c in FIG6 for axis in range(6)]

    # longest first, for a balanced pool
    def cost(k):  # rough seconds of work, to start the longest first
        if k.kind in ("mujoco", "multisine"):
            return 3.0
        if k.kind == "sine":
            return 6.0 / max(k.w, 1.0) + 1.0
        steps = k.stop_time / (k.step_size or 5e-4)
        return steps * (1e-2 if "nonlinear" in k.key[0] else 1.5e-4)

    tasks.sort(key=lambda k: -cost(k))
    t = time.perf_counter()
    results = parallel_map(_run, tasks, cluster=s.cluster, progress=s.progress, desc="co-simulations", ssp=ssp,
                           label=_label)
    timing["co-simulations (wall)"] = time.perf_counter() - t
    by_key = {k: v for k, v, _ in results}
    cpu = {}
    for k, _, dt in results:
        group = k[0]
        cpu[group] = cpu.get(group, 0.0) + dt
    for g, dt in sorted(cpu.items()):
        timing[f"  {g} (summed over workers)"] = dt

    # ---------------- assemble
    t = time.perf_counter()
    res: Dict[str, Any] = {"provenance": {
        "version": __version__, "commit": _git_commit(), "ssp": ssp, "python": _platform.python_version(),
        "machine": _platform.platform(),
        "settings": {"points": s.points, "amplitude_m": s.amplitude, "cluster": str(s.cluster),
                     "start_values": common},
        "models": models_from}}
    fig6 = {"curves": {}}
    crosscheck = {}
    for c in FIG6:
        pts: List[FRFPoint] = [by_key[("fig6", c.name, i)] for i in range(len(w))]
        H = np.array([p.H for p in pts])
        Ta = loops[c.name].base_response(w)[0]
        fig6["curves"][c.name] = _curve_dict(c, w, H, pts, Ta)
        crosscheck[c.name] = _crosscheck(w, H, Ta)
    res["fig6"] = fig6
    res["crosscheck"] = crosscheck
    res["fig7"] = _fig7(by_key, s.nonlinear_check)
    res["fig8"] = _fig8(by_key, s.nonlinear_check)
    res["fig9"] = _fig9(by_key, loops, w, cont_x5)
    res["stability_boundary"] = boundary
    res["jacobi_spectral_radius"] = jacobi
    res["analytic_dense"] = {"w_rad_s": w_dense.tolist(),
                             **{n: (None if v is None else {"mag_dB": _db(v).tolist(),
                                                             "phase_deg": np.degrees(np.angle(v)).tolist()})
                                for n, v in dense.items()}}
    res["fig6"]["passive_peaks"] = _refined_peaks(loops["passive"], w_dense, dense["passive"])
    res["continuous_above_300"] = {n: {"max_dB_vs_passive": float(np.max(_db(v) - _db(continuous_hf["passive"])))}
                                   for n, v in continuous_hf.items() if n != "passive"}
    res["passive"] = passive_facts(plant)
    res["vs_passive"] = _vs_passive(loops, dense, w_dense)
    res["mujoco"] = _mujoco(by_key, mujoco_ran, s.mujoco)
    six = _six_by_six(by_key, loops, w_dense, plant) if s.six_by_six else None
    if six is not None:
        res["transmissibility_6x6"] = six
    res["claims"] = _claims(res, dense, w_dense)
    timing["analysis"] = time.perf_counter() - t

    t = time.perf_counter()
    _figures(out, res, dense, w_dense, by_key)
    if six is not None:
        _figure_6x6(out / "fig6x6.png", six, dense, w_dense)
    timing["figures"] = time.perf_counter() - t
    timing["total"] = time.perf_counter() - t_all
    res["timing_s"] = timing
    with open(out / "results.json", "w", encoding="utf-8") as f:
        json.dump(res, f, indent=1, default=_json_default)
        f.write("\n")
    report = _report(res)
    (out / "report.md").write_text(report, encoding="utf-8")
    (out / "report.html").write_text(_html(report), encoding="utf-8")
    return res


#: the MuJoCo check's base axes: x and pitch (translation and rotation)
MUJOCO_AXES = (0, 4)
#: the column difference (relative to the driven output) the MuJoCo check is held to; see
#: ``tests/independent/test_mujoco_agreement.py`` for what it measures
MUJOCO_BAND = 1e-3
_AXIS_NAMES = ("x", "y", "z", "phi", "theta", "psi")


def _mujoco_available() -> bool:
    from stewart_cosim.independent.transmissibility import available

    return available()


def _mujoco(by_key, ran: bool, asked: bool) -> dict:
    """The MuJoCo check's points (``ran``), or why there are none."""
    if not ran:
        return {"ran": False, "reason": "not installed (pip install mujoco)" if asked else "not asked for (--no-mujoco)"}
    pts = [v for k, v in by_key.items() if k[0] == "mujoco"]
    pts.sort(key=lambda p: (p["axis"], p["w_rad_s"]))
    worst = max(pts, key=lambda p: p["column_rel_error"])
    return {"ran": True, "points": pts, "max_column_rel_error": worst["column_rel_error"],
            "worst_at": {"axis": _AXIS_NAMES[worst["axis"]], "w_rad_s": worst["w_rad_s"]},
            "max_abs_dB": max(abs(p["mujoco_dB"] - p["ours_dB"]) for p in pts),
            "max_abs_deg": max(abs((p["mujoco_phase_deg"] - p["ours_phase_deg"] + 180.0) % 360.0 - 180.0) for p in pts),
            "band": MUJOCO_BAND, "within_band": worst["column_rel_error"] < MUJOCO_BAND,
            "what": "passive platform, base sine along x and pitch, all six payload outputs fitted for their steady "
                    "state in MuJoCo (stewart_cosim.independent.transmissibility), against the linearised continuous "
                    "plant; column_rel_error = max |T_mujoco - T_ours| over the six outputs / |T_ours| of the driven one"}


def _six_by_six(by_key, loops, w_dense, plant) -> dict:
    """The co-simulated 6 x 6 transmissibility of each Fig. 6 curve beside the analytic one (see
    :mod:`stewart_cosim.experiments.six_axis`): matrices at the lines, singular values, the worst
    direction and the agreement; the analytic singular values on the dense grid for the figure."""
    from stewart_cosim.experiments.six_axis import AXES, agreement, findings, rotation_length, singular_values

    L = rotation_length(plant)
    out = {"rotation_length_m": L, "axes": list(AXES),
           "convention": "T[k][i][j]: payload pose i per unit base pose j at w_rad_s[k] (m/m, rad/rad, m/rad, rad/m); "
                         "singular values of S T S^-1, S = diag(1, 1, 1, L, L, L): rotations as arc length at the "
                         "payload joints' radius L",
           "method": "co-simulation, one run per base axis with a periodic random multisine on that axis, all six "
                     "payload outputs read, H1 estimate at the lines; analytic: the discrete loop's 6 x 6",
           "dense_w_rad_s": w_dense.tolist(), "cases": {}}
    for c in FIG6:
        cols = [by_key[("t6x6", c.name, j)] for j in range(6)]
        w = np.asarray(cols[0]["w"])
        Tc = np.stack([np.asarray(col["column"]) for col in cols], axis=2).transpose(1, 0, 2)  # (n, 6 out, 6 in)
        loop = loops[c.name]
        Ta = loop.base_response_matrix(w)
        out["w_rad_s"] = w.tolist()
        out["cases"][c.name] = {
            "label": c.label,
            "cosim": {"real": Tc.real.tolist(), "imag": Tc.imag.tolist()},
            "analytic": {"real": Ta.real.tolist(), "imag": Ta.imag.tolist()},
            "singular_values_cosim": singular_values(Tc, L).tolist(),
            "singular_values_analytic": singular_values(Ta, L).tolist(),
            "singular_values_dense": singular_values(loop.base_response_matrix(w_dense), L).tolist(),
            "min_coherence": min(col["min_coherence"] for col in cols),
            "findings": findings(loop, w_dense, L),
            "agreement": agreement(Tc, Ta, L),
        }
    return out


def _vs_passive(loops, dense, w_dense) -> dict:
    """Each tuning against the passive platform (analytic discrete loops, base x to payload x).

    Per tuning: the attenuation at 1 and 60.6 rad/s [dB], the largest difference from
    the passive curve below and from 300 rad/s [dB] (on the dense grid), and the
    frequencies where the closed-loop curve crosses the passive one (each refined by
    bisection on the analytic loops to 1e-6 relative).
    """
    def gap(name, w):
        w = np.atleast_1d(np.asarray(w, dtype=float))
        return _db(loops[name].base_response(w)[0]) - _db(loops["passive"].base_response(w)[0])

    pd = _db(dense["passive"])
    low = w_dense < 300.0
    out = {}
    for c in FIG6:
        n = c.name
        if c.controller is None or dense.get(n) is None:
            continue
        d = _db(dense[n]) - pd
        crossings = []
        for i in np.nonzero(np.sign(d[:-1]) * np.sign(d[1:]) < 0)[0]:
            a, b = float(w_dense[i]), float(w_dense[i + 1])
            ga = float(gap(n, a)[0])
            while b / a > 1.0 + 1e-6:
                m = math.sqrt(a * b)
                gm = float(gap(n, m)[0])
                if (gm > 0) == (ga > 0):
                    a, ga = m, gm
                else:
                    b = m
            crossings.append(math.sqrt(a * b))
        out[n] = {"attenuation_dB_at_1_rad_s": float(-_db(loops[n].base_response(np.array([1.0]))[0])[0]),
                  "attenuation_dB_at_60.6_rad_s": float(-_db(loops[n].base_response(np.array([60.6]))[0])[0]),
                  "max_dB_vs_passive_below_300_rad_s": float(d[low].max()),
                  "max_dB_vs_passive_from_300_rad_s": float(d[~low].max()),
                  "min_dB_vs_passive_from_300_rad_s": float(d[~low].min()),
                  "crosses_passive_at_rad_s": crossings}
    return out


def _system_models(ssp: str, start_values: Mapping[str, Any]):
    """The plant the system runs and the controller's model of it, read from its components.

    Returns ``(plant, model, how)``: the plant's platform parameters (``plant.*``) and
    the controller's (``controller.model.*``, the rest of its platform taken from the
    plant) as the system sets them up with ``start_values``. A system whose components
    lack them (a vendor's plant or controller) gets the calibrated platform, and ``how``
    says so.
    """
    from stewart_model import Platform
    from stewart_model.parameter_table import INERTIA_PARAMETERS, PLATFORM_PARAMETERS, platform_from_values

    from cosim.errors import UnknownVariableError
    from cosim.master.simulation import Simulation

    calibrated = Platform.from_calibration()
    with Simulation(ssp, start_values=dict(start_values), record=False) as sim:
        def read(prefix, specs):
            try:
                return {p.name: np.array([sim.get_value(prefix + n) for n in p.scalar_names()], dtype=float)
                        .reshape(p.shape) for p in specs}
            except UnknownVariableError as e:
                return e

        plant_values = read("plant.", PLATFORM_PARAMETERS)
        model_values = read("controller.model.", INERTIA_PARAMETERS)
    how = []
    if isinstance(plant_values, Exception):
        plant = calibrated
        how.append(f"plant: the calibrated platform (the system's plant has no platform parameters: {plant_values})")
    else:
        plant = platform_from_values(plant_values)
        how.append("plant: the platform parameters of the system's plant")
    if isinstance(model_values, Exception):
        model = plant
        how.append(f"controller model: the plant (the system's controller has no model parameters: {model_values})")
    else:
        model = platform_from_values(model_values, defaults=plant)
        how.append("controller model: the controller's model.* parameters")
    return plant, model, "; ".join(how)


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, complex):
        return [o.real, o.imag]
    raise TypeError(type(o).__name__)


def _curve_dict(c: Curve, w, H, pts, Ta) -> dict:
    return {
        "label": c.label, "paper": c.paper, "w_rad_s": w.tolist(), "mag_dB": _db(H).tolist(),
        "phase_deg": np.degrees(np.angle(H)).tolist(), "analytic_mag_dB": _db(Ta).tolist(),
        "analytic_phase_deg": np.degrees(np.angle(Ta)).tolist(),
        "converged": [p.converged for p in pts], "settle_time_s": [p.settle_time for p in pts],
        "simulated_time_s": float(sum(p.simulated_time for p in pts)),
    }


def _crosscheck(w, H, Ta, floor_db=-60.0) -> dict:
    sel = _db(Ta) > floor_db
    ddb = np.abs(_db(H) - _db(Ta))[sel]
    dph = np.abs(np.degrees(np.angle(H / Ta)))[sel]
    return {"points_compared": int(sel.sum()), "max_abs_dB": float(ddb.max(initial=0.0)),
            "max_abs_deg": float(dph.max(initial=0.0)), "floor_dB": floor_db}


def _stability_boundary(analytic: AnalyticSystem) -> dict:
    """Largest and smallest common scale of the model's payload mass and inertia that keep the
    loop stable, per tuning (bisection on log scale; the loop at scale 1 is stable)."""
    out = {}
    for name, (wo, wc) in TUNINGS.items():
        from stewart_ladrc.law import LADRCParams

        p = LADRCParams(wo, wc)

        def stable(x):
            return analytic.loop(p, mass_scale=x, inertia_scale=x).stable

        def edge(lo, hi):  # stable(lo) != stable(hi); log bisection to 0.1 %
            while hi / lo > 1.001:
                mid = math.sqrt(lo * hi)
                if stable(mid) == stable(lo):
                    lo = mid
                else:
                    hi = mid
            return math.sqrt(lo * hi)

        up = 1.0
        while stable(up) and up < 1e4:
            up *= 2.0
        upper = edge(up / 2.0, up) if up < 1e4 else None
        dn = 1.0
        while stable(dn) and dn > 1e-4:
            dn /= 2.0
        lower = edge(dn, dn * 2.0) if dn > 1e-4 else None
        out[name] = {"largest_stable_scale": upper, "smallest_stable_scale": lower,
                     "note": "scale of the controller model's payload mass and inertia; plant unchanged; "
                             "None: stable over the whole range searched (1e-4 to 1e4)"}
    return out


def _amplitude(run, t_from):
    t = run["time"]
    sel = t >= t_from
    return fit_sine(t[sel], run[PAYLOAD_X][sel], 60.6).amplitude


def _forces(run):
    f = np.max(np.abs(np.column_stack([run[n] for n in FORCES])))
    cmd = np.max(np.abs(np.column_stack([run[n] for n in COMMANDS])))
    return float(f), float(cmd), bool(cmd > U_MAX)


def _fig7(by_key, nonlinear) -> dict:
    o, c = by_key[("fig7", "open")], by_key[("fig7", "closed")]
    ao, ac = _amplitude(o, 6.0), _amplitude(c, 1.0)
    fo, cmdo, _ = _forces(o)
    fc, cmdc, sat = _forces(c)
    d = {"base_amplitude_m": 1e-4, "w_rad_s": 60.6, "open_amplitude_m": ao, "closed_amplitude_m": ac,
         "ratio_closed_over_open": ac / ao, "attenuation_dB": float(-_db(ac / ao)),
         "closed_peak_force_N": fc, "closed_peak_command_N": cmdc, "force_limit_N": U_MAX, "limit_active": sat}
    if nonlinear:
        n = by_key[("fig7_nonlinear", "closed")]
        k = min(len(n["time"]), len(c["time"]))
        d["nonlinear_closed_max_difference_m"] = float(np.max(np.abs(n[PAYLOAD_X][:k] - c[PAYLOAD_X][:k])))
        d["nonlinear_closed_compared_s"] = float(n["time"][k - 1])
    return d


def _shock_metrics(run, settle=True, edge=None) -> dict:
    """Peaks, settling and forces of a shock run; with ``edge`` [s] also the payload's
    excursion while the pulse lasts (from 0.1 s - edge to 0.101 s + edge): its signed
    extreme and that over the base's peak displacement."""
    t, x = run["time"], run[PAYLOAD_X]
    after = t >= 0.1
    pk = peak(x[after])
    st = settling_time(t, x, band=0.02, final=0.0, reference=pk, start=0.1) if settle else None
    f, cmd, sat = _forces(run)
    later = t >= 0.1 + 5e-3  # the ringing after the pulse (1 ms) is over
    out = {"peak_m": pk, "peak_after_pulse_m": peak(x[later]) if later.any() else None, "settling_2pct_s": st,
           "peak_force_N": f, "peak_command_N": cmd, "limit_active": sat}
    if edge is not None:
        during = (t >= 0.1 - edge) & (t <= 0.101 + edge)
        k = int(np.argmax(np.abs(x[during])))
        extreme = float(x[during][k])
        base = float(np.max(np.abs(run[BASE_X])))
        out["during_pulse_extreme_m"] = extreme
        out["during_pulse_over_base_peak"] = extreme / base
    return out


def _fig8(by_key, nonlinear) -> dict:
    o = _shock_metrics(by_key[("fig8", "open")])
    c = _shock_metrics(by_key[("fig8", "closed")])
    d = {"open_peak_m": o["peak_m"], "closed_peak_m": c["peak_m"], "open_settling_s": o["settling_2pct_s"],
         "closed_settling_s": c["settling_2pct_s"], "peak_ratio_closed_over_open": c["peak_m"] / o["peak_m"],
         "closed_peak_force_N": c["peak_force_N"], "closed_peak_command_N": c["peak_command_N"],
         "limit_active": c["limit_active"], "settling_definition": "2 % of the peak, measured from the pulse at 0.1 s",
         "pulse": "base x 1e-3 m, 1 ms wide at t = 0.1 s; ideal rectangle: the displacement steps on the 2 kHz grid, "
                  "velocity and acceleration reported as 0",
         "edge_study_step_s": FIG8_FINE_STEP, "edges": {}}
    for E in FIG8_EDGES:
        oo = _shock_metrics(by_key[("fig8_edge", "open", E)], settle=False, edge=E)
        cc = _shock_metrics(by_key[("fig8_edge", "closed", E)], edge=E)
        d["edges"][f"{E * 1e3:g} ms"] = {"edge_s": E, "open": oo, "closed": cc,
                                          "peak_ratio_closed_over_open": cc["peak_m"] / oo["peak_m"]}
    if nonlinear:
        n = by_key[("fig8_nonlinear", "closed")]
        lin = by_key[("fig8", "closed")]
        k = min(len(n["time"]), len(lin["time"]))
        d["nonlinear_closed_max_difference_m"] = float(np.max(np.abs(n[PAYLOAD_X][:k] - lin[PAYLOAD_X][:k])))
        d["nonlinear_closed_peak_m"] = peak(n[PAYLOAD_X][n["time"] >= 0.1])
    return d


def _fig9(by_key, loops, w, cont_x5) -> dict:
    d = {}
    for c in FIG9:
        L = loops[c.name]
        entry = {"label": c.label, "stable": L.stable, "spectral_radius": L.spectral_radius,
                 "mass_scale": c.mass_scale, "inertia_scale": c.inertia_scale}
        if c.name == "x1":
            entry["note"] = "the Fig. 6 purple curve"
        elif L.stable:
            pts = [by_key[("fig9", c.name, i)] for i in range(len(w))]
            H = np.array([p.H for p in pts])
            Ta = L.base_response(w)[0]
            entry.update(_curve_dict(c, w, H, pts, Ta))
            entry["crosscheck"] = _crosscheck(w, H, Ta)
        else:
            entry["curve"] = None
            entry["note"] = "unstable: no frequency response exists, none is plotted"
        run = by_key.get(("fig9_run", c.name))
        if run is not None:
            x = run[PAYLOAD_X]
            entry["cosim_shock_run"] = {"peak_m_first_0.3s": peak(x[run["time"] <= 0.3]), "peak_m_last_0.1s":
                                        peak(x[run["time"] >= run["time"][-1] - 0.1]),
                                        "peak_command_N": _forces(run)[1]}
        d[c.name] = entry
    d["x5"]["continuous_time_max_real_pole_1_per_s"] = float(np.max(cont_x5.real))
    return d


# --------------------------------------------------------------------------- the claims
def _loop_source(res) -> str:
    """Where the report's transmissibilities at given frequencies come from: the analytic 2 kHz loop, which
    the co-simulated points match (the crosscheck's largest difference)."""
    worst = max(c["max_abs_dB"] for c in res["crosscheck"].values())
    return f" (the 2 kHz loop, analytic; the co-simulated points agree within {worst:.1e} dB)"


def _plateau_text(passive: dict) -> str:
    """The passive plateau as the report states it, everywhere the same: value, what it is, how it is approached.

    Two numbers describe the passive curve's high end and must not be mistaken for each
    other: its value at 1000 rad/s, the end of the Fig. 6 grid (the 2 kHz loop), and
    its limit as the frequency goes to infinity (the continuous model:
    ``C A B_a + C B_v``, :func:`stewart_cosim.experiments.passive.plateau`), which the
    curve approaches from above.
    """
    t = passive.get("transmissibility_dB", {})
    near = f"; {t['3000']:.2f} dB at 3000 rad/s" if "3000" in t else ""
    return (f"levels off at {passive['plateau_dB']:.1f} dB (its limit as ω → ∞ in the continuous model, "
            f"{passive['plateau']:+.3f} times the base motion{near})")


def _claims(res, dense, w_dense) -> List[dict]:
    rows = []

    def row(claim, ours, agrees, why=""):
        rows.append({"claim": claim, "ours": ours, "agrees": agrees, "why_not": why})

    pd = _db(dense["passive"])
    pks = sorted(res["fig6"]["passive_peaks"], key=lambda p: -p["mag_dB"])[:2]
    pks.sort(key=lambda p: p["w_rad_s"])
    ok = len(pks) == 2 and all(abs(p["w_rad_s"] / t - 1) < 0.005 for p, t in zip(pks, (60.6, 116.0)))
    row("Passive peaks at 60.6 and 116.0 rad/s", " and ".join(f"{p['w_rad_s']:.2f}" for p in pks) + " rad/s "
        f"(co-simulated points agree with the analytic curve within {res['crosscheck']['passive']['max_abs_dB']:.1e} dB)",
        "yes" if ok else "no", "calibrated to them: the paper gives no joint geometry and no damping")
    mx = max(p["mag_dB"] for p in pks)
    row("Open-loop maximum 24.6 dB", f"{mx:.2f} dB", "yes" if abs(mx - 24.6) < 0.3 else "no", "calibrated to it")
    # attenuation below 300 rad/s
    txt, ok = [], True
    for n in ("ladrc_100_100", "ladrc_500_100", "ladrc_500_500"):
        v = res["vs_passive"][n]
        worst = v["max_dB_vs_passive_below_300_rad_s"]
        up = [x for x in v["crosses_passive_at_rad_s"] if x < 300.0]
        ok &= worst < 0
        txt.append(f"{n}: max {worst:+.1f} dB vs passive" + (f" (above passive from {up[0]:.0f} rad/s)" if up else ""))
    row("Below 300 rad/s the amplification is attenuated significantly", "; ".join(txt), "yes" if ok else "partly",
        "" if ok else "a closed loop with a low observer bandwidth rises above the passive curve below 300 rad/s")
    # about 30 dB at low frequency
    lf = {n: float(-_db(dense[n])[0]) for n in ("ladrc_100_100", "ladrc_500_100", "ladrc_500_500")}
    row("About 30 dB attenuation at low frequency", ", ".join(f"{n}: {v:.1f} dB at 1 rad/s" for n, v in lf.items()),
        "partly", "about 30 dB holds for w_o = w_c = 100 only; the higher bandwidths attenuate far more, and the "
                  "attenuation grows by 20 dB per decade as the frequency falls (the extended state integrates the "
                  "disturbance), so one number does not describe it")
    # as passive above 300 rad/s
    sel = w_dense >= 300
    txt, worst_all = [], -math.inf
    for n in ("ladrc_100_100", "ladrc_500_100", "ladrc_500_500"):
        diff = _db(dense[n])[sel] - pd[sel]
        worst_all = max(worst_all, float(np.abs(diff).max()))
        txt.append(f"{n}: {float(diff.min()):+.1f} to {float(diff.max()):+.1f} dB vs passive")
    passive_hf = float(pd[-1])
    cont = res["continuous_above_300"]
    row("Above 300 rad/s the closed loop performs as the passive platform", "; ".join(txt),
        "yes" if worst_all < 1.0 else "no",
        "" if worst_all < 1.0 else
        "above the disturbance-rejection bandwidth the loop's sensitivity exceeds 1 (the waterbed effect): the "
        "controllers with w_o = 500 rad/s amplify there. Not a sampling effect: the continuous-time design gives "
        + ", ".join(f"{n} up to {v['max_dB_vs_passive']:+.1f} dB" for n, v in cont.items()) + " vs passive. "
        f"The passive curve itself {_plateau_text(res['passive'])}, not the low-pass roll-off the paper describes: "
        f"at 1000 rad/s, the right end of Fig. 6, it is {passive_hf:.1f} dB{_loop_source(res)}, still on its way there "
        "(the legs' inertia couples base acceleration into the payload)")
    pf = res["passive"]
    ml = pf["massless_legs"]["transmissibility_dB"]
    row("The passive structure is a low-pass system (attenuates high frequencies)",
        f"passive transmissibility {float(pd[np.argmin(abs(w_dense - 300))]):.1f} dB at 300 rad/s and "
        f"{passive_hf:.1f} dB at 1000 rad/s{_loop_source(res)}; its limit as ω → ∞ {pf['plateau_dB']:.1f} dB "
        "(continuous model)",
        "partly", f"with the leg masses ({pf['leg_mass_kg']['lower']:.3g} kg stators, {pf['leg_mass_kg']['upper']:.3g} kg "
                  f"movers against a {pf['payload_mass_kg']:.3g} kg payload) base acceleration couples through the legs' "
                  f"inertia: the curve {_plateau_text(pf)} instead of falling with frequency; the same "
                  f"platform with massless legs gives {ml['300']:.1f}, {ml['1000']:.1f} and {ml['3000']:.1f} dB at "
                  f"300, 1000 and 3000 rad/s (20 dB per decade above k/c = {pf['damper_corner_rad_s']:.0f} rad/s, "
                  "where the dampers carry the base motion)" + _mujoco_plateau(res["mujoco"]))
    # resonance peaks disappear
    txt, ok = [], True
    for n in ("ladrc_100_100", "ladrc_500_100", "ladrc_500_500"):
        m = _db(dense[n])
        pk = [(a, b) for a, b in _local_peaks(w_dense, m) if b > -3.0]
        ok &= not pk
        txt.append(f"{n}: " + (", ".join(f"{b:+.1f} dB at {a:.0f} rad/s" for a, b in pk) if pk else "no peak above -3 dB"))
    row("The open-loop resonance peaks disappear", "; ".join(txt), "yes" if ok else "partly",
        "" if ok else "the lowest bandwidth leaves a residual peak")
    f7 = res["fig7"]
    r7 = f7["ratio_closed_over_open"]
    a7 = _agreement(r7, 1e-3)
    row("Fig. 7: the sine response is attenuated to 1/1000 of the open loop",
        f"1/{1 / r7:.0f} ({f7['attenuation_dB']:.1f} dB): {f7['open_amplitude_m']:.3e} m open, "
        f"{f7['closed_amplitude_m']:.3e} m closed; peak force {f7['closed_peak_force_N']:.1f} N, limit "
        f"{'active' if f7['limit_active'] else 'not reached'}", a7,
        "" if a7 == "yes" else
        f"the ratio is the closed-loop transmissibility at 60.6 rad/s ({-20 * math.log10(f7['closed_amplitude_m'] / 1e-4):.1f} dB "
        f"below the base) over the calibrated open-loop peak ({mx:.1f} dB): with the paper's own tuning and the physics "
        "of Table 1 it is 1/" f"{1 / r7:.0f}, not 1/1000")
    f8 = res["fig8"]
    so, sc = f8["open_settling_s"], f8["closed_settling_s"]
    a8 = "yes" if _agreement(so, 3.0) == "yes" and _agreement(sc, 0.05) == "yes" else \
        ("partly" if "no" not in (_agreement(so, 3.0), _agreement(sc, 0.05)) else "no")
    xm = res["passive"]["x_mode"]
    sigma_band = math.exp(-xm["decay_1_per_s"] * 3.0)
    row("Fig. 8: settling from 3 s to 0.05 s", f"{so:.2f} s open, {sc:.3f} s closed (2 % of the peak)", a8,
        "" if a8 == "yes" else
        "the settling time depends on the band chosen, which the paper does not give: the open loop decays with the "
        f"x mode (zeta = {xm['zeta']:.3f} at {xm['w_rad_s']:.1f} rad/s, decay rate {xm['decay_1_per_s']:.2f} 1/s), "
        f"so 3 s corresponds to a band of {sigma_band:.1%} of the "
        "peak; the closed loop settles faster than claimed")
    r8 = f8["peak_ratio_closed_over_open"]
    smooth = [d for d in f8["edges"].values() if d["edge_s"] > 0]
    a8b = _agreement(r8, 0.1)
    row("Fig. 8: the shock response is attenuated to 1/10",
        f"peak ratio 1/{1 / r8:.1f} with the ideal pulse at 2 kHz ({f8['open_peak_m']:.3e} m open, "
        f"{f8['closed_peak_m']:.3e} m closed, peak force {f8['closed_peak_force_N']:.1f} N, limit "
        f"{'active' if f8['limit_active'] else 'not reached'}); with smooth edges at 40 kHz: " +
        ", ".join(f"1/{1 / d['peak_ratio_closed_over_open']:.1f} (edge {d['edge_s'] * 1e3:g} ms, force "
                  f"{d['closed']['peak_force_N']:.0f} N{', limit active' if d['closed']['limit_active'] else ''})"
                  for d in smooth), a8b,
        "" if a8b == "yes" else "the ratio depends on how the pulse's edges are modelled (the ideal step has no "
        "velocity to drive the dampers) and on the force limit; see the edge table")
    f9 = res["fig9"]
    row("Fig. 9: with the model's mass and inertia x5 the response is only slightly larger",
        f"x5: {'stable' if f9['x5']['stable'] else 'UNSTABLE'} (spectral radius {f9['x5']['spectral_radius']:.4f}; "
        f"continuous-time loop also unstable, pole at Re = {f9['x5']['continuous_time_max_real_pole_1_per_s']:+.0f} 1/s); "
        f"x0.2: {'stable' if f9['x0.2']['stable'] else 'unstable'}",
        "no" if not f9["x5"]["stable"] else "yes",
        "overestimating mass and inertia x5 makes B^-1 five times too large: the loop gain b/b0 is ~5, beyond what "
        "w_o = w_c = 500 rad/s tolerates (largest stable scale "
        f"{res['stability_boundary']['ladrc_500_500']['largest_stable_scale']:.2f}); not a sampling effect, the "
        "continuous design is unstable too")
    if dense.get("x0.2") is not None:
        d02 = _db(dense["x0.2"]) - _db(dense["x1"])
        worst = float(np.abs(d02).max())
        wworst = float(w_dense[int(np.argmax(np.abs(d02)))])
        row("Fig. 9: modelling errors in B only slightly affect the response (x0.2)",
            f"x0.2 differs from the exact model by up to {worst:.1f} dB (at {wworst:.0f} rad/s); "
            f"{float(-_db(dense['x0.2'])[0]):.1f} dB of attenuation at 1 rad/s instead of {float(-_db(dense['x1'])[0]):.1f}",
            "yes" if worst < 3.0 else "partly",
            "" if worst < 3.0 else "a model with a fifth of the mass and inertia divides the effective loop gain "
            "b/b0 by about five: the loop is slower (spectral radius "
            f"{res['fig9']['x0.2']['spectral_radius']:.4f} against {res['fig9']['x1']['spectral_radius']:.4f}) "
            "and rejects less")
    return rows


def _mujoco_plateau(m) -> str:
    """What MuJoCo says of the plateau, for the claim it bears on ("" when it did not run)."""
    if not m["ran"]:
        return ""
    hf = [p for p in m["points"] if p["axis"] == 0 and p["w_rad_s"] >= 1000.0]
    return ("; MuJoCo, an independent multibody model of the same platform, gives the plateau too: "
            + ", ".join(f"{p['mujoco_dB']:.2f} dB at {p['w_rad_s']:g} rad/s (ours {p['ours_dB']:.2f})" for p in hf)
            + " (section 'Independent check: MuJoCo')")


# --------------------------------------------------------------------------- figures and report
def _save(fig, ax, path: Path, which: str = "major"):
    import matplotlib.pyplot as plt

    for a in np.atleast_1d(ax):
        a.grid(True, which=which, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")  # "tight": keeps the legends beside the axes
    plt.close(fig)


#: the axis label of angular frequency
OMEGA_LABEL = r"$\omega$ [rad/s]"


def _greek(label: str) -> str:
    r"""A curve label for a figure: w_o, w_c as the Greek letters they stand for (``LADRC $\omega_o$=100``)."""
    return label.replace("w_o", r"$\omega_o$").replace("w_c", r"$\omega_c$")


def _legend_beside(ax, **kwargs):
    """The legend to the right of the axes, where it covers no data."""
    kwargs.setdefault("fontsize", 7)
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, **kwargs)


def _open_vs_closed(ax, by_key, fig_name: str, title: str):
    """Payload x of the open and the closed loop of one experiment, in mm."""
    for case, color in (("open", "tab:blue"), ("closed", "tab:purple")):
        r = by_key[(fig_name, case)]
        ax.plot(r["time"], r[PAYLOAD_X] * 1e3, color=color, lw=0.8, label=f"{case} loop")
    ax.set_ylabel("payload x [mm]")
    _legend_beside(ax)
    ax.set_title(title)


def _figures(out: Path, res, dense, w_dense, by_key):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"passive": "tab:blue", "ladrc_100_100": "tab:red", "ladrc_500_100": "tab:orange",
              "ladrc_500_500": "tab:purple", "x0.2": "tab:green", "x5": "tab:brown"}
    # Fig. 6
    fig, ax = plt.subplots(2, 1, figsize=(10.5, 7), sharex=True)
    for name, c in res["fig6"]["curves"].items():
        ax[0].semilogx(w_dense, _db(dense[name]), color=colors[name], lw=1.2,
                       label=f"{_greek(c['label'])} (analytic)")
        ax[0].semilogx(c["w_rad_s"], c["mag_dB"], "o", color=colors[name], ms=4, mfc="none", label="co-simulated")
        ax[1].semilogx(w_dense, np.degrees(np.angle(dense[name])), color=colors[name], lw=1.2)
        ax[1].semilogx(c["w_rad_s"], c["phase_deg"], "o", color=colors[name], ms=4, mfc="none")
    ax[0].set_ylabel("|x_p / x_b| [dB]")
    ax[1].set_ylabel("phase [deg]")
    ax[1].set_xlabel(OMEGA_LABEL)
    ax[0].set_title("Fig. 6: base x -> payload x (lines: analytic discrete loop; circles: co-simulation)", fontsize=10)
    _legend_beside(ax[0])
    _save(fig, ax, out / "fig6.png", which="both")
    # Fig. 7
    fig, ax = plt.subplots(2, 1, figsize=(9, 6))
    _open_vs_closed(ax[0], by_key, "fig7", "Fig. 7: base x sine 0.1 mm at 60.6 rad/s")
    ax[0].set_xlabel("t [s]")
    r = by_key[("fig7", "closed")]
    ax[1].plot(r["time"], r[PAYLOAD_X] * 1e6, color="tab:purple", lw=0.8)
    ax[1].set_ylabel("closed loop payload x [um]")
    ax[1].set_xlabel("t [s]")
    _save(fig, ax, out / "fig7.png")
    # Fig. 8
    fig, ax = plt.subplots(3, 1, figsize=(9.5, 8))
    _open_vs_closed(ax[0], by_key, "fig8", "Fig. 8: base x pulse 1 mm, 1 ms at t = 0.1 s (ideal edges)")
    r = by_key[("fig8", "closed")]
    sel = r["time"] <= 0.4
    ax[1].plot(r["time"][sel], r[PAYLOAD_X][sel] * 1e3, color="tab:purple", lw=0.8)
    ax[1].set_ylabel("closed loop payload x [mm]")
    for n, col in zip(FORCES, plt.cm.viridis(np.linspace(0, 1, 6))):
        ax[2].plot(r["time"][sel], r[n][sel], color=col, lw=0.8, label=n.split(".")[-1])
    ax[2].axhline(U_MAX, color="k", ls=":", lw=0.8, label=f"$\\pm${U_MAX:g} N: the force limit u_max")
    ax[2].axhline(-U_MAX, color="k", ls=":", lw=0.8)
    ax[2].set_ylabel("leg force [N]")
    ax[2].set_xlabel("t [s]")
    _legend_beside(ax[2])
    _save(fig, ax, out / "fig8.png")
    # Fig. 9
    fig, ax = plt.subplots(figsize=(10.5, 4.5))
    ax.semilogx(w_dense, _db(dense["x1"]), color="tab:purple", lw=1.2, label="model exact (analytic)")
    for name in ("x0.2", "x5"):
        e = res["fig9"][name]
        if e["stable"]:
            ax.semilogx(w_dense, _db(dense[name]), color=colors[name], lw=1.2, label=f"{e['label']} (analytic)")
            ax.semilogx(e["w_rad_s"], e["mag_dB"], "o", color=colors[name], ms=4, mfc="none", label="co-simulated")
        else:  # no curve: said in the legend, beside the axes, where it covers none of the others
            ax.plot([], [], ls="none", marker="x", color=colors[name],
                    label=f"{e['label']}: closed loop UNSTABLE\n(spectral radius {e['spectral_radius']:.3f}): "
                          "no frequency response")
    ax.set_xlabel(OMEGA_LABEL)
    ax.set_ylabel("|x_p / x_b| [dB]")
    ax.set_title(r"Fig. 9: LADRC $\omega_o = \omega_c$ = 500 with model error in B (plant unchanged)", fontsize=10)
    _legend_beside(ax, fontsize=8)
    _save(fig, ax, out / "fig9.png", which="both")


def _figure_6x6(path: Path, six, dense, w_dense):
    """Singular values of the 6 x 6 against frequency: per curve of Fig. 6, the analytic ones as lines,
    the co-simulated as markers, and the x-axis element of Fig. 6 dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"passive": "tab:blue", "ladrc_100_100": "tab:red", "ladrc_500_100": "tab:orange",
              "ladrc_500_500": "tab:purple"}
    fig, axs = plt.subplots(2, 2, figsize=(11, 8), sharex=True, sharey=True)
    w = np.asarray(six["w_rad_s"])
    marks = slice(None, None, 3)
    for ax, (name, c) in zip(axs.flat, six["cases"].items()):
        sd = np.asarray(c["singular_values_dense"])
        sc = np.asarray(c["singular_values_cosim"])
        for k in range(6):
            ax.semilogx(w_dense, _db(sd[:, k]), color=colors[name], lw=1.4 if k == 0 else 0.8,
                        alpha=1.0 if k == 0 else 0.55, label="analytic sigma_1 .. sigma_6" if k == 0 else None)
            ax.semilogx(w[marks], _db(sc[marks, k]), "o", color=colors[name], ms=2.5, mfc="none",
                        label="co-simulated" if k == 0 else None)
        ax.semilogx(w_dense, _db(dense[name]), "k--", lw=0.9, label="x -> x (Fig. 6)")
        f = c["findings"]["sigma_max_peak"]
        ax.plot([f["w_rad_s"]], [f["dB"]], "kv", ms=6)
        ax.set_title(f"{c['label']}: sigma_1 peak {f['dB']:.1f} dB at {f['w_rad_s']:.0f} rad/s", fontsize=9)
        ax.legend(fontsize=7, loc="lower left")
    for ax in axs[1]:
        ax.set_xlabel("w [rad/s]")
    for ax in axs[:, 0]:
        ax.set_ylabel("singular values of T [dB]")
    fig.suptitle(f"6 x 6 transmissibility, base to payload (rotations as arc length at L = "
                 f"{six['rotation_length_m'] * 1e3:.0f} mm)", fontsize=10)
    _save(fig, axs.ravel(), path, which="both")


def _inline(text: str) -> str:
    """Markdown inline markup of our report (code, bold, images) to HTML."""
    import html
    import re

    text = html.escape(text, quote=False)
    text = re.sub(r"!\[([^\]]*)\]\(([^)]+)\)", r'<img alt="\1" src="\2" style="max-width:100%">', text)
    text = re.sub(r"`([^`]+)`", r"<code>\1</code>", text)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", text)


def _html(markdown: str) -> str:
    """A self-contained HTML page of the report (headings, paragraphs, tables, images)."""
    body, table, para = [], [], []

    def flush_para():
        if para:
            body.append("<p>" + _inline(" ".join(para)) + "</p>")
            para.clear()

    def flush_table():
        if table:
            rows = [r for r in table if not set(r.replace("|", "").strip()) <= {"-", " "}]
            cells = [[c.strip() for c in r.strip().strip("|").split("|")] for r in rows]
            html_rows = ["<tr>" + "".join(f"<th>{_inline(c)}</th>" for c in cells[0]) + "</tr>"]
            html_rows += ["<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in cells[1:]]
            body.append("<table>" + "".join(html_rows) + "</table>")
            table.clear()

    for line in markdown.splitlines():
        if line.startswith("|"):
            flush_para()
            table.append(line)
            continue
        flush_table()
        if line.startswith("#"):
            flush_para()
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{_inline(line.lstrip('#').strip())}</h{level}>")
        elif not line.strip():
            flush_para()
        else:
            para.append(line.strip())
    flush_para()
    flush_table()
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
             "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:3px 6px;"
             "font-size:90%;vertical-align:top}th{background:#eee}")
    return ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>stewart-cosim reproduction</title>"
            f"<style>{style}</style></head><body>" + "\n".join(body) + "</body></html>\n")


def _fmt(x, unit="", digits=3):
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float) and math.isinf(x):
        return "not settled"
    return f"{x:.{digits}g}{(' ' + unit) if unit else ''}"


def _span(values, scale: float, spec: str) -> str:
    """``"a to b"`` of the scaled values as ``spec`` formats them, or one number where both read the same."""
    lo, hi = (format(v * scale, spec) for v in (min(values), max(values)))
    return lo if lo == hi else f"{lo} to {hi}"


def _six_section(six) -> List[str]:
    cases = six["cases"]
    n = len(six["w_rad_s"])
    L = ["## The full 6 x 6 transmissibility\n",
         "Base motion in six axes to payload motion in six axes, 1 to 1000 rad/s: per curve of Fig. 6, six "
         f"co-simulations (one per base axis, a periodic random multisine of {n} lines on it, all six payload pose "
         "outputs read, H1 estimate at the lines), against the analytic discrete loop's 6 x 6. Singular values of "
         f"`S T S^-1`, `S = diag(1, 1, 1, L, L, L)`, L = {six['rotation_length_m'] * 1e3:.1f} mm (the payload joints' "
         "radius): a rotation counts as the arc length it moves the joints. The largest singular value bounds the "
         "payload's response to a base motion of any direction, as six-axis isolators are compared (Preumont 2007, "
         "Hauge & Campbell 2004).\n",
         "![6 x 6 transmissibility](fig6x6.png)\n",
         "| curve | largest singular value: peak | at [rad/s] | base direction | payload direction | x -> x peak "
         "(Fig. 6) | at [rad/s] | sigma_1 over x -> x | co-sim vs analytic: element | singular values |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for c in cases.values():
        f, a = c["findings"], c["agreement"]
        s1, xp = f["sigma_max_peak"], f["x_peak"]
        L.append(f"| {c['label']} | {s1['dB']:.2f} dB | {s1['w_rad_s']:.1f} | {s1['input_axes']} | "
                 f"{s1['output_axes']} | {xp['dB']:.2f} dB | {xp['w_rad_s']:.1f} | {f['sigma_over_x_dB']:+.2f} dB | "
                 f"{a['max_element_rel_error']:.1e} | {a['max_sigma_rel_error']:.1e} |")
    worst = max(cases.values(), key=lambda c: c["agreement"]["max_element_rel_error"])
    L.append(f"\nDirections: the axes holding at least 20 % of the singular vector's energy. Agreement: the largest "
             f"element difference at the {n} lines relative to the analytic largest singular value there, and the "
             f"largest relative difference of the singular values; the worst curve, {worst['label']}, differs by "
             f"{worst['agreement']['max_element_rel_error']:.1e}. The smallest coherence of all runs is "
             f"{min(c['min_coherence'] for c in cases.values()):.6f}.\n")
    return L


def _mujoco_section(m) -> List[str]:
    L = ["## Independent check: MuJoCo\n",
         "The passive platform built in MuJoCo from the same parameters (payload on a free joint, legs on ball and "
         "slide joints, the loops closed by equality constraints; MuJoCo's multibody algorithms do the dynamics, "
         "none of our equations enter), its base driven by a sine along x and along pitch, the six payload outputs "
         "fitted for their steady state (`stewart_cosim/independent/transmissibility.py`), against the "
         "transmissibility of our linearised continuous plant. Column difference: the largest |T_MuJoCo - T_ours| "
         f"over the six outputs, relative to |T_ours| of the driven output; held to {m['band']:g}.\n",
         "| base axis | w [rad/s] | MuJoCo [dB] | ours [dB] | MuJoCo [deg] | ours [deg] | column difference |",
         "|---|---|---|---|---|---|---|"]
    for p in m["points"]:
        L.append(f"| {_AXIS_NAMES[p['axis']]} | {p['w_rad_s']:g} | {p['mujoco_dB']:.4f} | {p['ours_dB']:.4f} | "
                 f"{p['mujoco_phase_deg']:.3f} | {p['ours_phase_deg']:.3f} | {p['column_rel_error']:.1e} |")
    L.append(f"\nLargest column difference {m['max_column_rel_error']:.1e} ({m['worst_at']['axis']} at "
             f"{m['worst_at']['w_rad_s']:g} rad/s), {'within' if m['within_band'] else '**outside**'} the band; "
             f"magnitudes within {m['max_abs_dB']:.1e} dB, phases within {m['max_abs_deg']:.1e} deg.\n")
    return L


def _report(res) -> str:
    L = []
    p = res["provenance"]
    L.append("# Reproduction of the paper's section 4 through the co-simulation\n")
    L.append(f"{_code_label(p['commit'], p['version'])}, Python {p['python']}, {p['machine']}. "
             f"System: `{p['ssp']}`. Every curve point and time history below is a co-simulation of the FMUs "
             "through our master at 2 kHz (Gauss-Seidel, plant then controller, the excitation last); lines in the "
             "figures are the analytic discrete loop (the linearised plant with the same holds, closed with the "
             "exact discrete LADRC). The analytic loop uses the same exact discretisation of the linearised plant "
             "(`DiscreteLinearPlant`) that the plant FMU steps with, so the cross-check below tests the master, the "
             "coupling and the controller, not the plant; the plant's discretisation has its own check against an "
             "ODE solver (`tests/unit/test_linearize.py`)"
             + (" and the plant model against MuJoCo (section 'Independent check: MuJoCo')" if res["mujoco"]["ran"]
                else "") + ".\n")
    L.append(f"Plant and controller model: {p.get('models', 'the calibrated platform')}"
             + (f", with {', '.join(f'{k} = {v}' for k, v in p['settings']['start_values'].items())}"
                if p.get("settings", {}).get("start_values") else "") + ".\n")
    L.append("## Paper's claims\n")
    L.append("| paper's claim | our result | agrees? | why not |")
    L.append("|---|---|---|---|")
    for r in res["claims"]:
        L.append(f"| {r['claim']} | {r['ours']} | {r['agrees']} | {r['why_not']} |")
    L.append("")
    L.append("## Fig. 6: transmissibility, base x to payload x\n")
    L.append("![Fig. 6](fig6.png)\n")
    L.append("| ω [rad/s] | " + " | ".join(res["fig6"]["curves"]) + " |")
    L.append("|---|" + "---|" * len(res["fig6"]["curves"]))
    curves = list(res["fig6"]["curves"].values())
    w = curves[0]["w_rad_s"]
    for i in range(0, len(w), max(1, len(w) // 10)):
        L.append(f"| {w[i]:.3g} | " + " | ".join(f"{c['mag_dB'][i]:.2f} dB" for c in curves) + " |")
    L.append("")
    L.append("**Cross-check** (co-simulated stepped sine against the analytic discrete loop, where |T| > -60 dB):\n")
    L.append("| curve | points | max difference [dB] | max difference [deg] |")
    L.append("|---|---|---|---|")
    for n, c in res["crosscheck"].items():
        L.append(f"| {n} | {c['points_compared']} | {c['max_abs_dB']:.2e} | {c['max_abs_deg']:.2e} |")
    L.append("")
    if res["mujoco"]["ran"]:
        L += _mujoco_section(res["mujoco"])
    if "transmissibility_6x6" in res:
        L += _six_section(res["transmissibility_6x6"])
    f7 = res["fig7"]
    L.append("## Fig. 7: sine 0.1 mm at 60.6 rad/s\n")
    L.append("![Fig. 7](fig7.png)\n")
    L.append(f"Steady amplitudes (least-squares fit of the fundamental): open {f7['open_amplitude_m']:.4e} m, closed "
             f"{f7['closed_amplitude_m']:.4e} m, ratio 1/{1 / f7['ratio_closed_over_open']:.0f} "
             f"({f7['attenuation_dB']:.1f} dB). Peak leg force {f7['closed_peak_force_N']:.2f} N (command "
             f"{f7['closed_peak_command_N']:.2f} N); the 50 N limit is {'active' if f7['limit_active'] else 'not reached'}.")
    if "nonlinear_closed_max_difference_m" in f7:
        L.append(f" The nonlinear plant gives the same closed-loop response within "
                 f"{f7['nonlinear_closed_max_difference_m']:.2e} m over {f7['nonlinear_closed_compared_s']:.1f} s.")
    L.append("\n")
    f8 = res["fig8"]
    L.append("## Fig. 8: shock, pulse 1 mm, 1 ms wide at t = 0.1 s\n")
    L.append("![Fig. 8](fig8.png)\n")
    L.append(f"Pulse model: {f8['pulse']}. Settling: {f8['settling_definition']}.\n")
    L.append(f"Peaks: open {f8['open_peak_m']:.4e} m, closed {f8['closed_peak_m']:.4e} m (ratio "
             f"1/{1 / f8['peak_ratio_closed_over_open']:.1f}); settling: open {_fmt(f8['open_settling_s'], 's')}, closed "
             f"{_fmt(f8['closed_settling_s'], 's')}. Peak leg force {f8['closed_peak_force_N']:.1f} N (command "
             f"{f8['closed_peak_command_N']:.1f} N): the 50 N limit is {'active' if f8['limit_active'] else 'not reached'}.")
    if "nonlinear_closed_max_difference_m" in f8:
        L.append(f" With the nonlinear plant the closed-loop peak is {f8['nonlinear_closed_peak_m']:.4e} m and the "
                 f"histories differ by at most {f8['nonlinear_closed_max_difference_m']:.2e} m.")
    L.append("\n\n**How much the result depends on the pulse's edges.** An ideal displacement step has infinite "
             "velocity and acceleration. The excitation reports them as 0 and the displacement jumps on the grid, so "
             "the damper's and the legs' inertial response to the edges is missing. A pulse with smooth edges (ramps "
             "of the given duration, continuous up to the fourth derivative, same area, half-amplitude width 1 ms) "
             "has exact velocity and acceleration, but at 2 kHz its edges fall between communication points and the "
             "plant sees the ideal pulse again. So the study runs the whole loop at "
             f"{1 / f8['edge_study_step_s'] / 1e3:g} kHz (the controller too: its exact discrete observer and "
             "pole-mapped gains keep the poles of the 2 kHz design):\n")
    L.append("| edge | open peak [m] | open peak after 0.105 s [m] | closed peak [m] | closed peak after 0.105 s [m] | "
             "closed / open | closed settling [s] | closed peak force [N] | limit |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for e, d in f8["edges"].items():
        L.append(f"| {'ideal' if d['edge_s'] == 0 else e} | {d['open']['peak_m']:.4e} | {d['open']['peak_after_pulse_m']:.4e} | "
                 f"{d['closed']['peak_m']:.4e} | {d['closed']['peak_after_pulse_m']:.4e} | "
                 f"1/{1 / d['peak_ratio_closed_over_open']:.1f} | {_fmt(d['closed']['settling_2pct_s'])} | "
                 f"{d['closed']['peak_force_N']:.1f} | {'active' if d['closed']['limit_active'] else 'no'} |")
    during = [d[loop]["during_pulse_over_base_peak"] for d in f8["edges"].values() if d["edge_s"] > 0
              for loop in ("open", "closed")]
    extreme = [abs(d[loop]["during_pulse_extreme_m"]) for d in f8["edges"].values() if d["edge_s"] > 0
               for loop in ("open", "closed")]
    if during:
        L.append(f"\nWith resolved edges the legs' inertia, the coupling by which the passive transmissibility "
                 f"{_plateau_text(res['passive'])}, moves the payload by {_span(during, 1.0, '+.3f')} times the base's peak "
                 f"displacement while the pulse lasts, open and closed loop alike: a {_span(extreme, 1e3, '.2f')} mm "
                 "excursion within the millisecond of the pulse, which no controller "
                 "limited to 50 N per leg can prevent. What differs between open and closed loop is the ringing "
                 "afterwards (columns 'after 0.105 s').\n")
    f9 = res["fig9"]
    L.append("## Fig. 9: model error in B (ω_o = ω_c = 500 rad/s)\n")
    L.append("![Fig. 9](fig9.png)\n")
    L.append("| case | stable | spectral radius of the discrete loop | note |")
    L.append("|---|---|---|---|")
    for n in ("x1", "x0.2", "x5"):
        e = f9[n]
        note = e.get("note", "")
        if n != "x1" and e["stable"] and "crosscheck" in e:
            note = f"co-simulation vs analytic: {e['crosscheck']['max_abs_dB']:.1e} dB, {e['crosscheck']['max_abs_deg']:.1e} deg"
        if "cosim_shock_run" in e:
            r = e["cosim_shock_run"]
            note += f"; co-simulated shock: peak {r['peak_m_first_0.3s']:.2e} m in the first 0.3 s, {r['peak_m_last_0.1s']:.2e} m in the last 0.1 s"
        L.append(f"| {e['label']} | {'yes' if e['stable'] else '**no**'} | {e['spectral_radius']:.5f} | {note} |")
    L.append("")
    L.append("## Stability boundary\n")
    L.append("Common scale factor on the controller model's payload mass and inertia (plant unchanged) at which the "
             "closed loop loses stability (analytic discrete loop, Gauss-Seidel coupling):\n")
    L.append("| tuning | smallest stable scale | largest stable scale |")
    L.append("|---|---|---|")
    for n, b in res["stability_boundary"].items():
        L.append(f"| {n} | {_fmt(b['smallest_stable_scale'])} | {_fmt(b['largest_stable_scale'])} |")
    L.append("\nWith the Jacobi scheme (one step of loop delay) the spectral radii are "
             + ", ".join(f"{n}: {v:.4f}" for n, v in res["jacobi_spectral_radius"].items()) + ".\n")
    L.append("## Where the time went\n")
    L.append("| phase | seconds |")
    L.append("|---|---|")
    for k, v in res["timing_s"].items():
        L.append(f"| {k} | {v:.1f} |")
    L.append("")
    return "\n".join(L)
