"""Regression scenarios: run the standard experiments on any system and compare with references.

For people who swap a vendor's controller or plant into the SSP and ask "does it
still behave?". The scenarios use only the names of ``fmus/INTERFACE.md`` and the
named parameter sets of the default SSP:

* ``sine``: closed loop (w_o = w_c = 500), base x sine 0.1 mm at 60.6 rad/s, 0.5 s;
* ``shock``: closed loop, base x pulse 1 mm, 1 ms at 0.1 s, 0.4 s;
* ``fig6_coarse``: the four Fig. 6 transmissibilities at six frequencies (stepped sine).

Each signal is compared with its reference inside a band, in the manner of
``fmpy.util.validate_signal``: the band is the reference, widened by ``dx``
samples horizontally and by ``rtol`` times the reference's range (plus ``atol``)
vertically. The stored references (``tests/data/reference``) come with the bands
they are checked with; the defaults are tight (our own system reproduces its
references to rounding), a vendor FMU will want ``--rtol`` of a few percent.
"""
from __future__ import annotations

import csv
import datetime
import math
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from stewart_cosim.tree import TREE_ROOT

__all__ = ["SCENARIOS", "REFERENCE_DIR", "Band", "SignalCheck", "ScenarioResult", "run_scenarios", "compare",
           "update_references", "write_junit", "table", "run_scenario"]

#: the package's regression references (the clone's ``tests/data/reference``, or the installed copy)
REFERENCE_DIR = TREE_ROOT / "tests" / "data" / "reference"

POSES = [f"plant.payload.pose[{i}]" for i in range(1, 7)]
FORCES = [f"controller.leg.force[{i}]" for i in range(1, 7)]
FIG6_W = (1.0, 10.0, 60.6, 116.0, 300.0, 1000.0)
FIG6_CURVES = ("passive", "ladrc_100_100", "ladrc_500_100", "ladrc_500_500")


@dataclass(frozen=True)
class Band:
    """Tolerance band: ``|y - y_ref| <= atol + rtol * range(y_ref)``, ``dx`` samples of time slack."""

    rtol: float = 1e-6
    atol: float = 1e-15
    dx: int = 0


@dataclass(frozen=True)
class Scenario:
    name: str
    kind: str  # "time" or "frf"
    parameter_sets: tuple = ()
    stop_time: float = 0.0
    output: tuple = ()
    band: Band = Band()
    description: str = ""


SCENARIOS: Dict[str, Scenario] = {
    "sine": Scenario("sine", "time", ("ladrc_500_500", "sine_60.6"), 0.5, tuple(POSES + FORCES), Band(1e-6, 1e-15),
                     "closed loop 500/500, base x sine 0.1 mm at 60.6 rad/s"),
    "shock": Scenario("shock", "time", ("ladrc_500_500", "shock"), 0.4, tuple(POSES + FORCES), Band(1e-6, 1e-15),
                      "closed loop 500/500, base x pulse 1 mm, 1 ms at t = 0.1 s"),
    "fig6_coarse": Scenario("fig6_coarse", "frf", (), 0.0, ("mag_dB", "phase_deg"), Band(0.0, 1e-3),
                            "Fig. 6 transmissibilities base x -> payload x, stepped sine at 6 frequencies; "
                            "band: 1e-3 dB and 1e-3 deg"),
}


@dataclass
class SignalCheck:
    """The comparison of one signal."""

    scenario: str
    signal: str
    passed: bool
    worst: float  #: largest |y - y_ref| found
    allowed: float  #: band half-width at the worst point
    at: float  #: time (or frequency) of the worst point
    message: str = ""

    @property
    def ratio(self) -> float:
        return self.worst / self.allowed if self.allowed > 0 else (0.0 if self.worst == 0 else math.inf)


@dataclass
class ScenarioResult:
    scenario: str
    checks: List[SignalCheck] = field(default_factory=list)
    wall_time: float = 0.0
    error: Optional[str] = None

    @property
    def passed(self) -> bool:
        return self.error is None and all(c.passed for c in self.checks)


# --------------------------------------------------------------------------- running
def _run_time(ssp, sc: Scenario, set_values) -> Dict[str, np.ndarray]:
    from cosim.master.simulation import simulate_ssp

    res = simulate_ssp(ssp, stop_time=sc.stop_time, parameter_set=list(sc.parameter_sets), start_values=set_values,
                       output=list(sc.output))
    return {n: np.asarray(res[n]) for n in res.dtype.names}


def _run_frf(ssp, sc: Scenario, set_values, cluster=None) -> Dict[str, np.ndarray]:
    from cosim.analysis.frequency import stepped_sine
    from stewart_cosim.experiments.paper import BASE_X, PAYLOAD_X

    rows = {"curve": [], "w_rad_s": [], "mag_dB": [], "phase_deg": []}
    for curve in FIG6_CURVES:
        f = stepped_sine(ssp, BASE_X, PAYLOAD_X, FIG6_W, parameter_set=curve, start_values=set_values, cluster=cluster)
        rows["curve"] += [curve] * len(FIG6_W)
        rows["w_rad_s"] += list(f.w)
        rows["mag_dB"] += list(f.mag_dB)
        rows["phase_deg"] += list(f.phase_deg)
    return {k: np.array(v) for k, v in rows.items()}


def run_scenario(ssp, name: str, set_values=None, cluster=None) -> Dict[str, np.ndarray]:
    sc = SCENARIOS[name]
    set_values = dict(set_values or {})
    return _run_time(ssp, sc, set_values) if sc.kind == "time" else _run_frf(ssp, sc, set_values, cluster)


# --------------------------------------------------------------------------- files
def write_table(path: Path, data: Dict[str, np.ndarray]):
    names = list(data)
    n = len(next(iter(data.values())))
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(names)
        for i in range(n):
            w.writerow([repr(float(data[k][i])) if data[k].dtype.kind == "f" else str(data[k][i]) for k in names])


def read_table(path: Path) -> Dict[str, np.ndarray]:
    with open(path, newline="", encoding="utf-8") as f:
        r = csv.reader(f)
        names = next(r)
        rows = list(r)
    out = {}
    for j, n in enumerate(names):
        col = [row[j] for row in rows]
        try:
            out[n] = np.array([float(x) for x in col])
        except ValueError:
            out[n] = np.array(col)
    return out


# --------------------------------------------------------------------------- comparing
def _band_check(scenario, name, x, y, y_ref, band: Band) -> SignalCheck:
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    if y.shape != y_ref.shape:
        return SignalCheck(scenario, name, False, math.inf, 0.0, float("nan"),
                           f"{len(y)} samples against {len(y_ref)} in the reference (different stop time or step?)")
    rng = float(np.max(y_ref) - np.min(y_ref)) if y_ref.size else 0.0
    w = band.atol + band.rtol * rng
    lo = (minimum_filter1d(y_ref, size=2 * band.dx + 1) if band.dx else y_ref) - w
    hi = (maximum_filter1d(y_ref, size=2 * band.dx + 1) if band.dx else y_ref) + w
    excess = np.maximum(y - hi, lo - y)
    dev = np.abs(y - y_ref)
    k = int(np.argmax(dev))
    passed = bool(np.all(excess <= 0)) and bool(np.all(np.isfinite(y)))
    msg = "" if passed else (f"{int(np.sum(excess > 0))} of {len(y)} samples outside the band "
                             f"(+-{w:.3g}); worst |deviation| {dev[k]:.3g} at {x[k]:.6g}")
    return SignalCheck(scenario, name, passed, float(dev[k]), w, float(x[k]), msg)


def compare(name: str, data: Dict[str, np.ndarray], reference: Dict[str, np.ndarray],
            band: Optional[Band] = None) -> List[SignalCheck]:
    """Check every signal of a scenario against its reference."""
    sc = SCENARIOS[name]
    band = band or sc.band
    checks = []
    if sc.kind == "time":
        x = reference["time"]
        for n in sc.output:
            if n not in data:
                checks.append(SignalCheck(name, n, False, math.inf, 0.0, float("nan"), "not in the result"))
                continue
            checks.append(_band_check(name, n, x, data[n], reference[n], band))
    else:
        for curve in FIG6_CURVES:
            sel, ref_sel = data["curve"] == curve, reference["curve"] == curve
            x = reference["w_rad_s"][ref_sel]
            for n in sc.output:
                y, yr = data[n][sel], reference[n][ref_sel]
                if n == "phase_deg":  # compare angles modulo 360
                    y = yr + (y - yr + 180.0) % 360.0 - 180.0
                checks.append(_band_check(name, f"{curve}.{n}", x, y, yr, band))
    return checks


def run_scenarios(ssp, reference_dir: Path = REFERENCE_DIR, names: Sequence[str] = tuple(SCENARIOS),
                  set_values=None, band: Optional[Band] = None, cluster=None) -> List[ScenarioResult]:
    """Run the scenarios on ``ssp`` and compare each with its stored reference."""
    out = []
    for name in names:
        t0 = time.perf_counter()
        r = ScenarioResult(name)
        ref_path = Path(reference_dir) / f"{name}.csv"
        try:
            if not ref_path.exists():
                raise FileNotFoundError(f"no reference {ref_path}; create it with `stewart-cosim regress --update`")
            data = run_scenario(ssp, name, set_values, cluster)
            r.checks = compare(name, data, read_table(ref_path), band)
        except Exception as e:  # a failing run is a failed scenario, reported, not a crash
            r.error = f"{type(e).__name__}: {e}"
        r.wall_time = time.perf_counter() - t0
        out.append(r)
    return out


def update_references(ssp, reference_dir: Path = REFERENCE_DIR, names: Sequence[str] = tuple(SCENARIOS),
                      commit: Optional[str] = "unknown", cluster=None) -> List[Path]:
    """Regenerate the references and their README's provenance.

    ``commit`` is the clone's git commit, or ``None`` when run from an installed package
    (the README then names the package's version).
    """
    reference_dir = Path(reference_dir)
    reference_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in names:
        p = reference_dir / f"{name}.csv"
        write_table(p, run_scenario(ssp, name, cluster=cluster))
        paths.append(p)
    _write_readme(reference_dir, commit)
    return paths


def _write_readme(reference_dir: Path, commit: Optional[str]):
    from stewart_cosim.experiments.reproduce import _code_label

    today = datetime.date.today().isoformat()
    lines = ["# Regression references", "",
             "Produced by `stewart-cosim regress --update` (module `stewart_cosim.experiments.regress`) on the default system",
             "(`ssp/` packed with the FMUs built from the same commit), Gauss-Seidel at 2 kHz.", "",
             f"Provenance: {_code_label(commit)}, {today}.", "",
             "| file | scenario | compared within |", "|---|---|---|"]
    for sc in SCENARIOS.values():
        b = sc.band
        band = (f"{b.rtol:g} x range + {b.atol:g}" if sc.kind == "time" else f"{b.atol:g} (dB or deg)")
        lines.append(f"| `{sc.name}.csv` | {sc.description} | {band} |")
    lines += ["", "Time series: one row per communication point, `time` then the payload pose and leg forces",
              "(full precision). `fig6_coarse.csv`: curve, angular frequency [rad/s], magnitude [dB], phase [deg].",
              "", "Regenerate after an intended change of the FMUs or the master:", "",
              "    stewart-cosim regress --update", "",
              "and say in the commit why the references moved.", ""]
    (reference_dir / "README.md").write_text("\n".join(lines), encoding="utf-8")


# --------------------------------------------------------------------------- reporting
def table(results: List[ScenarioResult]) -> str:
    """A readable pass/fail table with the worst deviation per signal."""
    rows = [("scenario", "signal", "result", "worst |dev|", "band", "dev/band", "at")]
    for r in results:
        if r.error:
            rows.append((r.scenario, "-", "ERROR", "-", "-", "-", r.error[:60]))
            continue
        for c in r.checks:
            rows.append((r.scenario, c.signal, "pass" if c.passed else "FAIL", f"{c.worst:.3g}", f"{c.allowed:.3g}",
                         f"{c.ratio:.3g}", f"{c.at:.6g}"))
    widths = [max(len(str(row[i])) for row in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(str(v).ljust(wd) for v, wd in zip(row, widths)) for row in rows]
    lines.insert(1, "  ".join("-" * wd for wd in widths))
    n_fail = sum(1 for r in results for c in r.checks if not c.passed) + sum(1 for r in results if r.error)
    lines.append("")
    lines.append("all scenarios pass" if n_fail == 0 else f"{n_fail} check(s) failed")
    return "\n".join(lines)


def write_junit(results: List[ScenarioResult], path: Path):
    """JUnit XML: one testsuite per scenario, one testcase per signal."""
    suites = ET.Element("testsuites", name="stewart-cosim regress")
    for r in results:
        failures = sum(1 for c in r.checks if not c.passed)
        s = ET.SubElement(suites, "testsuite", name=r.scenario, tests=str(max(len(r.checks), 1)),
                          failures=str(failures), errors="1" if r.error else "0", time=f"{r.wall_time:.3f}")
        if r.error:
            tc = ET.SubElement(s, "testcase", classname=r.scenario, name="run")
            ET.SubElement(tc, "error", message=r.error).text = r.error
        for c in r.checks:
            tc = ET.SubElement(s, "testcase", classname=r.scenario, name=c.signal)
            if not c.passed:
                ET.SubElement(tc, "failure", message=c.message).text = c.message
    ET.ElementTree(suites).write(path, encoding="utf-8", xml_declaration=True)
