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
``--rtol``, ``--atol`` and ``--dx`` replace only that part of each scenario's band
(:func:`Band.replace`): ``--rtol 0.02`` keeps the absolute floor ``atol``, so a signal
that is rounding noise in the reference (the payload's y under an x excitation,
range 1e-21 m) stays inside its band.

A system whose components name their variables otherwise (a vendor's controller
with ``u[i]`` in mN in place of ``leg.force[i]`` in N, connected by the SSD with a
``LinearTransformation``) is compared through its connections
(:func:`signal_sources`): a scenario signal that the system lacks is the output of
the default system (``ssp/SystemStructure.ssd``) that feeds some input there, so the
system's source of that same input, through the connection's transformation, stands
in for it. A signal that cannot be found this way either is skipped, and the table
says so.
"""
from __future__ import annotations

import csv
import dataclasses
import datetime
import math
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from stewart_cosim.tree import TREE_ROOT

__all__ = ["SCENARIOS", "REFERENCE_DIR", "Band", "SignalCheck", "SignalSource", "ScenarioResult", "run_scenarios",
           "compare", "update_references", "write_junit", "table", "run_scenario", "signal_sources"]

#: the package's regression references (the clone's ``tests/data/reference``, or the installed copy)
REFERENCE_DIR = TREE_ROOT / "tests" / "data" / "reference"
#: the system the references come from, whose connections say what each scenario signal feeds
REFERENCE_SYSTEM = TREE_ROOT / "ssp" / "SystemStructure.ssd"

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

    def replace(self, rtol: Optional[float] = None, atol: Optional[float] = None, dx: Optional[int] = None) -> "Band":
        """This band with the parts given replaced and the others kept (the command line's
        ``--rtol``, ``--atol``, ``--dx``: ``--rtol 0.02`` keeps the absolute floor)."""
        given = {k: v for k, v in (("rtol", rtol), ("atol", atol), ("dx", dx)) if v is not None}
        return dataclasses.replace(self, **given)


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
    skipped: bool = False  #: not compared: the system has no such signal (``message`` says why)
    compared_as: str = ""  #: the system's expression compared, when not the signal itself (``0.001 * controller.u[1]``)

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
        return self.error is None and all(c.passed or c.skipped for c in self.checks)


@dataclass(frozen=True)
class SignalSource:
    """Where a scenario signal comes from in the system under test: ``factor * source + offset``.

    ``source`` is ``None`` when the system has nothing for it (``reason`` says why).
    """

    signal: str
    source: Optional[str]
    factor: float = 1.0
    offset: float = 0.0
    reason: str = ""

    @property
    def direct(self) -> bool:
        return self.source == self.signal and self.factor == 1.0 and self.offset == 0.0

    @property
    def expression(self) -> str:
        if self.source is None or self.direct:
            return ""
        text = self.source if self.factor == 1.0 else f"{self.factor:g} * {self.source}"
        return text if self.offset == 0.0 else f"{text} {'+' if self.offset > 0 else '-'} {abs(self.offset):g}"


def _reference_feeds() -> Dict[str, List[str]]:
    """In the default system: output -> the inputs it feeds (direct connections, as its SSD lists them)."""
    from cosim.ssp import read_ssd

    feeds: Dict[str, List[str]] = {}
    for c in read_ssd(REFERENCE_SYSTEM).system.connections:
        feeds.setdefault(c.start, []).append(c.end)
    return feeds


def signal_sources(ssp, names: Sequence[str], ssd_name: Optional[str] = None) -> Dict[str, SignalSource]:
    """How to get each of ``names`` (the scenarios' signals) from the system ``ssp``.

    A name the system has is taken as it is. For one it lacks, the default system's
    connections give the inputs that signal feeds there (``controller.leg.force[1]``
    feeds ``plant.leg.force[1]``); if the system under test feeds one of them from an
    output of its own (``controller.u[1]``, factor 0.001), that output, transformed as
    the connection says, is the signal. Otherwise the signal is skipped.

    Returns
    -------
    dict
        name -> :class:`SignalSource`.
    """
    from cosim.master.simulation import Simulation

    sim = Simulation(ssp, ssd_name=ssd_name, record=False)
    try:
        known = {f"{c}.{v.name}" for c in sim.component_names for v in sim.model_descriptions[c].modelVariables
                 if v.type != "String"}
        fed_by = {str(l.target): l for l in sim.links}
    finally:
        sim.close()
    feeds = None
    out: Dict[str, SignalSource] = {}
    for n in names:
        if n in known:
            out[n] = SignalSource(n, n)
            continue
        feeds = _reference_feeds() if feeds is None else feeds
        targets = feeds.get(n, [])
        link = next((fed_by[t] for t in targets if t in fed_by and str(fed_by[t].source) in known), None)
        if link is None:
            why = (f"not a variable of this system, and none of the inputs it feeds in the default system "
                   f"({', '.join(targets)}) is fed here" if targets else
                   "not a variable of this system (and it feeds nothing in the default system)")
            out[n] = SignalSource(n, None, reason=why)
        else:
            out[n] = SignalSource(n, str(link.source), link.factor, link.offset,
                                  f"feeds {link.target} as {n} does in the default system")
    return out


# --------------------------------------------------------------------------- running
def _run_time(ssp, sc: Scenario, set_values, sources: Optional[Dict[str, SignalSource]] = None
              ) -> Dict[str, np.ndarray]:
    """Run a time scenario; the result under the scenario's names (through ``sources``, if given)."""
    from cosim.master.simulation import simulate_ssp

    if sources is None:
        sources = {n: SignalSource(n, n) for n in sc.output}
    record = list(dict.fromkeys(s.source for s in sources.values() if s.source is not None))
    res = simulate_ssp(ssp, stop_time=sc.stop_time, parameter_set=list(sc.parameter_sets), start_values=set_values,
                       output=record)
    out = {"time": np.asarray(res["time"])}
    for n, s in sources.items():
        if s.source is not None:
            out[n] = s.factor * np.asarray(res[s.source]) + s.offset if not s.direct else np.asarray(res[n])
    return out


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


def run_scenario(ssp, name: str, set_values=None, cluster=None, sources: Optional[Dict[str, SignalSource]] = None
                 ) -> Dict[str, np.ndarray]:
    """Run one scenario; ``sources`` (:func:`signal_sources`) maps a time scenario's signals."""
    sc = SCENARIOS[name]
    set_values = dict(set_values or {})
    return _run_time(ssp, sc, set_values, sources) if sc.kind == "time" else _run_frf(ssp, sc, set_values, cluster)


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
            band: Optional[Band] = None, sources: Optional[Dict[str, SignalSource]] = None) -> List[SignalCheck]:
    """Check every signal of a scenario against its reference.

    ``band`` replaces the scenario's band; ``sources`` (:func:`signal_sources`) says which
    signals were taken through a connection (shown in the table) and which are skipped.
    """
    sc = SCENARIOS[name]
    band = band or sc.band
    checks = []
    if sc.kind == "time":
        x = reference["time"]
        for n in sc.output:
            src = (sources or {}).get(n)
            if src is not None and src.source is None:
                checks.append(SignalCheck(name, n, False, math.nan, 0.0, math.nan, src.reason, skipped=True))
                continue
            if n not in data:
                checks.append(SignalCheck(name, n, False, math.inf, 0.0, float("nan"), "not in the result"))
                continue
            check = _band_check(name, n, x, data[n], reference[n], band)
            if src is not None and not src.direct:
                check.compared_as = src.expression
            checks.append(check)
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
                  set_values=None, band: Optional[Band] = None, cluster=None, *, rtol: Optional[float] = None,
                  atol: Optional[float] = None, dx: Optional[int] = None) -> List[ScenarioResult]:
    """Run the scenarios on ``ssp`` and compare each with its stored reference.

    ``band`` replaces every scenario's band; ``rtol``, ``atol``, ``dx`` replace only that
    part of each (:meth:`Band.replace`). Signals the system names otherwise are found
    through its connections (:func:`signal_sources`), or skipped.
    """
    out = []
    sources = None
    for name in names:
        t0 = time.perf_counter()
        r = ScenarioResult(name)
        ref_path = Path(reference_dir) / f"{name}.csv"
        sc = SCENARIOS[name]
        try:
            if not ref_path.exists():
                raise FileNotFoundError(f"no reference {ref_path}; create it with `stewart-cosim regress --update`")
            mapping = None
            if sc.kind == "time":
                if sources is None:
                    sources = signal_sources(ssp, [n for s in SCENARIOS.values() if s.kind == "time" for n in s.output])
                mapping = {n: sources[n] for n in sc.output}
            data = run_scenario(ssp, name, set_values, cluster, mapping)
            r.checks = compare(name, data, read_table(ref_path), band or sc.band.replace(rtol, atol, dx), mapping)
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
            rows.append((r.scenario, "-", "ERROR", "-", "-", "-", "(below)"))
            continue
        for c in r.checks:
            signal = f"{c.signal} = {c.compared_as}" if c.compared_as else c.signal
            if c.skipped:
                rows.append((r.scenario, signal, "skip", "-", "-", "-", "-"))
                continue
            rows.append((r.scenario, signal, "pass" if c.passed else "FAIL", f"{c.worst:.3g}", f"{c.allowed:.3g}",
                         f"{c.ratio:.3g}", f"{c.at:.6g}"))
    widths = [max(len(str(row[i])) for row in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(str(v).ljust(wd) for v, wd in zip(row, widths)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * wd for wd in widths))
    n_fail = (sum(1 for r in results for c in r.checks if not (c.passed or c.skipped))
              + sum(1 for r in results if r.error))
    skipped = [c for r in results for c in r.checks if c.skipped]
    mapped = {c.signal: c.compared_as for r in results for c in r.checks if c.compared_as}
    lines.append("")
    for r in results:
        if r.error:  # in full: the message names the variable and what to do
            lines.append(f"{r.scenario}: error: {r.error}")
    if mapped:
        lines.append(f"{len(mapped)} signal(s) are not variables of this system and were compared through the "
                     "connection that feeds the same input as in the default system (shown as 'signal = ...')")
    for c in skipped:
        lines.append(f"{c.scenario}: skipped {c.signal}: {c.message}")
    verdict = "all scenarios pass" if n_fail == 0 else f"{n_fail} check(s) failed"
    if skipped:
        verdict += f" ({len(skipped)} signal(s) skipped, not compared)"
    lines.append(verdict)
    return "\n".join(lines)


def write_junit(results: List[ScenarioResult], path: Path):
    """JUnit XML: one testsuite per scenario, one testcase per signal."""
    suites = ET.Element("testsuites", name="stewart-cosim regress")
    for r in results:
        failures = sum(1 for c in r.checks if not (c.passed or c.skipped))
        s = ET.SubElement(suites, "testsuite", name=r.scenario, tests=str(max(len(r.checks), 1)),
                          failures=str(failures), errors="1" if r.error else "0",
                          skipped=str(sum(1 for c in r.checks if c.skipped)), time=f"{r.wall_time:.3f}")
        if r.error:
            tc = ET.SubElement(s, "testcase", classname=r.scenario, name="run")
            ET.SubElement(tc, "error", message=r.error).text = r.error
        for c in r.checks:
            tc = ET.SubElement(s, "testcase", classname=r.scenario, name=c.signal)
            if c.skipped:
                ET.SubElement(tc, "skipped", message=c.message).text = c.message
            elif not c.passed:
                ET.SubElement(tc, "failure", message=c.message).text = c.message
            elif c.compared_as:
                ET.SubElement(tc, "system-out").text = f"compared as {c.compared_as}"
    ET.ElementTree(suites).write(path, encoding="utf-8", xml_declaration=True)
