"""Other co-simulation masters (libcosimpy, ecospy) for the benchmarks, each run in a child process.

Each timed run of an external tool is a fresh ``python benchmarks/external_tools.py
--child SPEC`` process. That keeps their native thread pools, loggers and FMU
unloading away from the benchmark process, lets ecospy get the environment it
needs (its ``libecosc.so`` links ``libtbb.so.12``, which ``pip install tbb`` puts in
``<venv>/lib``, not on the loader's path: the child gets that folder on
``LD_LIBRARY_PATH``), and a crash at process exit cannot take the benchmark down.
The child times only the stepping (instantiation and initialization excluded, as
for our master) and prints one line ``@@BENCH {json}`` with microseconds per step,
CPU seconds per step (all threads), the time reached and the values read at the
end, or the error.

Also here: what each tool does with an SSP, and :func:`flatten_for_other_tools`,
which rewrites an SSP folder into the dialect both tools read (see its docstring).

Both tools step the FMUs of a system in parallel threads (libcosim: its worker
pool; ecos: ``std::execution::par`` on TBB). pythonfmu FMUs run Python, so those
threads take turns at the GIL, and the handovers between CPUs cost more than the
stepping: on 2 idle CPUs the tools ran 1.3-5x slower than on one. The benchmark
therefore runs each tool both as it comes (all CPUs) and pinned to one CPU
(``pin=``), where the FMUs step one after the other.

Tools and their coupling scheme:

- libcosimpy 0.0.6 (libcosim, OSP): ``fixed_step_algorithm``; all FMUs step (on a
  worker thread pool), then all connections are transferred: Jacobi. Time is an
  integer count of nanoseconds (exact for 0.5 ms). ``step()`` initializes on its
  first call, so the child takes one untimed step and times the other n - 1
  (``observer=False``: n - 2 timed without an observer, then one untimed step with
  a last-value observer attached, to read the results).
- ecospy 0.7.2 (ecos): fixed-step, Jacobi; time accumulated by adding the step
  (0.9999999999999453 after 2000 steps of 0.5 ms). ``init()`` is separate;
  all n steps are timed.
"""
from __future__ import annotations

import copy
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Optional, Sequence

HERE = Path(__file__).resolve().parent
MARK = "@@BENCH "
INSTALL_HINT = "pip install -r benchmarks/requirements.txt"

TOOLS = {
    "libcosim": {"module": "libcosimpy", "scheme": "Jacobi"},
    "ecos": {"module": "ecospy", "scheme": "Jacobi"},
}


# --------------------------------------------------------------------------- parent side
def version(dist: str) -> str:
    try:
        from importlib import metadata

        return metadata.version(dist)
    except Exception:
        return "?"


def label(tool: str) -> str:
    """``libcosimpy 0.0.6``: the module and its installed version."""
    module = TOOLS[tool]["module"]
    return f"{module} {version(module)}" if importlib.util.find_spec(module) else module


def tbb_lib_dir() -> Optional[Path]:
    """The folder holding ``libtbb.so.12`` from the ``tbb`` wheel (``<prefix>/lib``), if any."""
    candidates = [Path(sys.prefix) / "lib", Path(sys.base_prefix) / "lib"]
    try:
        from importlib import metadata

        for f in metadata.files("tbb") or ():
            if f.name.startswith("libtbb.so"):
                candidates.insert(0, Path(f.locate()).parent)
    except Exception:
        pass
    for d in candidates:
        if (d / "libtbb.so.12").exists():
            return d.resolve()
    return None


def pin_cpu() -> Optional[int]:
    """The CPU the pinned variants run on (the last one this process may use), or None if pinning is impossible."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    cpus = sorted(os.sched_getaffinity(0))
    return cpus[-1] if len(cpus) > 1 else None


class pinned:
    """Context manager: every thread of this process runs on ``cpu`` only, restored afterwards."""

    def __init__(self, cpu: int):
        self.cpu = cpu
        self.saved: Dict[int, set] = {}

    def __enter__(self):
        for tid in (int(t) for t in os.listdir("/proc/self/task")):
            try:
                self.saved[tid] = os.sched_getaffinity(tid)
                os.sched_setaffinity(tid, {self.cpu})
            except OSError:  # a thread that just ended
                pass
        return self

    def __exit__(self, *exc):
        for tid, cpus in self.saved.items():
            try:
                os.sched_setaffinity(tid, cpus)
            except OSError:
                pass


def availability(tool: str) -> Optional[str]:
    """None if the tool can be run here, else a one-line reason (with the install line)."""
    module = TOOLS[tool]["module"]
    if importlib.util.find_spec(module) is None:
        return f"{module} not installed ({INSTALL_HINT})"
    if tool == "ecos" and tbb_lib_dir() is None:
        return f"ecospy is installed but libtbb.so.12 is not (pip install tbb; {INSTALL_HINT})"
    return None


def child_env(tool: str) -> Dict[str, str]:
    env = dict(os.environ)
    if tool == "ecos":
        lib = str(tbb_lib_dir())
        env["LD_LIBRARY_PATH"] = os.pathsep.join([lib] + [p for p in env.get("LD_LIBRARY_PATH", "").split(os.pathsep)
                                                          if p])
    return env


@dataclass
class ToolRun:
    ok: bool
    us_per_step: float = float("nan")
    cpu_per_step: float = float("nan")
    steps: int = 0
    time: float = float("nan")
    values: Dict[str, float] = field(default_factory=dict)
    error: str = ""
    note: str = ""


def run_tool(tool: str, ssp: Path, steps: int, h: float, read: Sequence[str], parameter_set: Optional[str] = None,
             observer: bool = True, pin: Optional[int] = None, timeout: float = 900.0) -> ToolRun:
    """Run one tool on ``ssp`` for ``steps`` steps of ``h`` in a child process.

    ``pin``: a CPU number; the child then runs on that CPU only (set before the tool
    is loaded, so its thread pools see one CPU and step the FMUs one after the other).
    """
    spec = {"tool": tool, "ssp": str(ssp), "steps": int(steps), "h": float(h), "read": list(read),
            "parameter_set": parameter_set, "observer": bool(observer), "pin": pin}
    try:
        proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", json.dumps(spec)],
                              env=child_env(tool), capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return ToolRun(False, error=f"timed out after {timeout:.0f} s")
    line = next((l for l in reversed(proc.stdout.splitlines()) if l.startswith(MARK)), None)
    if line is None:
        tail = (proc.stderr.strip().splitlines() or proc.stdout.strip().splitlines() or ["no output"])[-1]
        return ToolRun(False, error=f"child exited {proc.returncode}: {tail[:300]}")
    d = json.loads(line[len(MARK):])
    run = ToolRun(**d)
    if proc.returncode != 0 and run.ok:
        run.note = f"(child exited {proc.returncode} after reporting)"
    return run


def read_ssd_text(ssp: Path) -> str:
    if ssp.is_dir():
        return (ssp / "SystemStructure.ssd").read_text(encoding="utf-8")
    with zipfile.ZipFile(ssp) as z:
        return z.read("SystemStructure.ssd").decode("utf-8")


def flatten_for_other_tools(ssp: Path, out_dir: Path, set_name: str = "bench") -> Path:
    """Rewrite an SSP into the dialect libcosim and ecos both apply fully; return the folder.

    What it changes (the system stays the same; checked afterwards by comparing
    results with our master):

    1. ``xmlns:osp`` is declared on the SSD root instead of on ``osp:Algorithm``:
       libcosim 0.0.6 iterates the children of ``osp:Algorithm`` in a Boost
       property tree, where a namespace declaration is the child ``<xmlattr>``, and
       refuses the package with ``Unknown algorithm: <xmlattr>``.
    2. The ParameterBindings of each component are merged (later bindings override
       earlier ones, as SSP says) into one ``.ssv`` per component, all carrying the
       same ParameterSet name ``set_name``: libcosim's default parameter set holds
       only the *first* binding of each component, and ecos applies no binding
       unless a set name is given at ``init`` (and then only the bindings whose
       ParameterSet has that name).
    """
    from cosim.ssp import NS

    from lxml import etree

    out_dir = Path(out_dir)
    if out_dir.exists():
        shutil.rmtree(out_dir)
    if ssp.is_dir():
        shutil.copytree(ssp, out_dir)
    else:
        with zipfile.ZipFile(ssp) as z:
            z.extractall(out_dir)
    ssd_path = out_dir / "SystemStructure.ssd"
    tree = etree.parse(str(ssd_path))
    root = tree.getroot()
    q = lambda p, t: f"{{{NS[p]}}}{t}"  # noqa: E731
    for comp in root.iter(q("ssd", "Component")):
        bindings = comp.find(q("ssd", "ParameterBindings"))
        if bindings is None:
            continue
        merged: Dict[str, "etree._Element"] = {}
        for b in bindings.findall(q("ssd", "ParameterBinding")):
            if b.get("source"):
                pset = etree.parse(str(out_dir / b.get("source"))).getroot()
            else:
                pset = b.find(f"{q('ssd', 'ParameterValues')}/{q('ssv', 'ParameterSet')}")
            if pset is None:
                continue
            prefix = b.get("prefix", "")
            for p in pset.iter(q("ssv", "Parameter")):
                p = copy.deepcopy(p)
                p.set("name", prefix + p.get("name"))
                merged[p.get("name")] = p
        for b in list(bindings):
            bindings.remove(b)
        ssv = etree.Element(q("ssv", "ParameterSet"), nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]},
                            version="1.0", name=set_name)
        params = etree.SubElement(ssv, q("ssv", "Parameters"))
        for p in merged.values():
            params.append(p)
        etree.cleanup_namespaces(ssv)
        rel = f"resources/bench_{comp.get('name')}.ssv"
        etree.ElementTree(ssv).write(str(out_dir / rel), xml_declaration=True, encoding="UTF-8", pretty_print=True)
        etree.SubElement(bindings, q("ssd", "ParameterBinding"), source=rel)
    tree.write(str(ssd_path), xml_declaration=True, encoding="UTF-8", pretty_print=True)
    # the namespace: textual, lxml keeps declarations where they were parsed
    text = ssd_path.read_text(encoding="utf-8")
    decl = re.search(r'\sxmlns:osp="[^"]*"', text)
    if decl:
        text = text.replace(decl.group(0), "")  # every occurrence
        text = re.sub(r"<ssd:SystemStructureDescription\b", "<ssd:SystemStructureDescription" + decl.group(0),
                      text, count=1)
        ssd_path.write_text(text, encoding="utf-8")
    return out_dir


# --------------------------------------------------------------------------- child side
def _child_libcosim(spec: dict) -> dict:
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    h_ns = round(spec["h"] * 1e9)
    try:
        ex = CosimExecution.from_ssp_file(spec["ssp"], step_size=h_ns)
    except AssertionError:
        return {"ok": False, "error": get_last_error_message() or "cannot create the execution"}
    slaves = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {}
    for name in spec["read"]:
        comp, var = name.split(".", 1)
        v = next((v for v in ex.slave_variables(slaves[comp]) if v.name.decode() == var), None)
        if v is None or v.type != CosimVariableType.REAL.value:
            return {"ok": False, "error": f"no Real variable {name}"}
        refs[name] = (slaves[comp], v.reference)
    n = spec["steps"]
    obs = None
    if spec["observer"]:
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
    if not ex.step(1):  # initializes
        return {"ok": False, "error": "first step failed: " + get_last_error_message()}
    timed = n - 1 if spec["observer"] else n - 2
    w0, c0 = time.perf_counter(), time.process_time()
    ok = ex.step(timed)
    w1, c1 = time.perf_counter(), time.process_time()
    if not ok:
        return {"ok": False, "error": "stepping failed: " + get_last_error_message()}
    if obs is None:  # attach the observer for the last step only, to read the results
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        ex.step(1)
    t_ns = ex.status().current_time
    values = {name: obs.last_real_values(i, [r])[0] for name, (i, r) in refs.items()}
    return {"ok": True, "us_per_step": (w1 - w0) / timed * 1e6, "cpu_per_step": (c1 - c0) / timed * 1e6,
            "steps": round(t_ns / h_ns), "time": t_ns * 1e-9, "values": values}


def _child_ecos(spec: dict) -> dict:
    from ecospy import EcosLib, EcosSimulation

    EcosLib.set_log_level("err")
    try:
        sim = EcosSimulation(ssp_path=spec["ssp"], step_size=spec["h"])
    except Exception as e:
        return {"ok": False, "error": str(e)}
    if not sim.init(parameter_set=spec["parameter_set"]):
        return {"ok": False, "error": "init failed: " + EcosLib.get_last_error()}
    n = spec["steps"]
    w0, c0 = time.perf_counter(), time.process_time()
    t = sim.step(n)
    w1, c1 = time.perf_counter(), time.process_time()
    values = {}
    for name in spec["read"]:
        comp, var = name.split(".", 1)
        values[name] = sim.get_real(f"{comp}::{var}")
    note = ""
    if spec["parameter_set"] is None:
        note = "no parameter set named"
    result = {"ok": True, "us_per_step": (w1 - w0) / n * 1e6, "cpu_per_step": (c1 - c0) / n * 1e6,
              "steps": round(t / spec["h"]), "time": t, "values": values, "note": note}
    try:
        sim.terminate()
    except Exception:
        pass
    return result


def _child(spec: dict) -> None:
    if spec.get("pin") is not None:
        os.sched_setaffinity(0, {int(spec["pin"])})  # before any thread exists: all inherit it
    try:
        result = (_child_libcosim if spec["tool"] == "libcosim" else _child_ecos)(spec)
    except Exception as e:  # report, never hang the parent
        result = {"ok": False, "error": f"{type(e).__name__}: {e}"}
    sys.stdout.write(MARK + json.dumps(result) + "\n")
    sys.stdout.flush()


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--child":
        sys.path.insert(0, str(HERE.parent))
        _child(json.loads(sys.argv[2]))
    else:
        print(__doc__)
        for t in TOOLS:
            print(f"{t}: {availability(t) or 'available'}")
