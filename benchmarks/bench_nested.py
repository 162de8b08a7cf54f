"""Stepping cost of a nested system against the same system written flat, side by side.

The default system (plant + LADRC + excitation, ``stewart_cosim.system.default_ssp``) as it is
(flat), and rewritten with the plant and the controller inside a nested system
``Isolator`` two levels deep (``Isolator.Loop.plant``, ``Isolator.Loop.controller``):
every connection between the excitation and the plant then runs through two levels of
system connectors. The master reads the nested SSD and flattens it
(:func:`cosim.ssp.flatten_system`), so both step one flat system; this measures that
nesting costs nothing per step, and checks that both runs give the same doubles.

Run: ``python benchmarks/bench_nested.py [--steps 20000] [--repeat 5]``.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def nest(flat_ssp: Path, out: Path) -> Path:
    """The default system with plant and controller in ``Isolator.Loop``; returns the package folder."""
    from cosim import ssp as S

    src = out / "flat"
    S.SSPPackage(flat_ssp)  # readable
    shutil.unpack_archive(str(flat_ssp), str(src), "zip")
    st = S.read_ssd(src)
    top = st.system
    inner_names = {"plant", "controller"}
    loop = S.System("Loop", components=[c for c in top.components if c.name in inner_names])
    iso = S.System("Isolator", systems=[loop])
    outer = [c for c in top.components if c.name not in inner_names]
    links = []
    for c in top.connections:
        a_in, b_in = c.start_element in inner_names, c.end_element in inner_names
        if a_in and b_in:
            loop.connections.append(c)
            continue
        if not a_in and not b_in:
            links.append(c)
            continue
        # across the boundary: through a connector of Loop and of Isolator named after the inner end
        inner_elem, inner_conn = (c.start_element, c.start_connector) if a_in else (c.end_element, c.end_connector)
        comp = next(x for x in loop.components if x.name == inner_elem)
        declared = comp.connector(inner_conn)
        name = f"{inner_elem}_{inner_conn}".replace("[", "_").replace("]", "").replace(".", "_")
        kind = "input" if declared.kind == "input" else "output"
        for system in (loop, iso):
            system.connectors.append(S.Connector(name, kind, declared.type, declared.unit))
        if kind == "input":
            loop.connections.append(S.Connection(None, name, inner_elem, inner_conn))
            iso.connections.append(S.Connection(None, name, "Loop", name))
            outer_end = (c.start_element, c.start_connector) if b_in else (c.end_element, c.end_connector)
            links.append(S.Connection(outer_end[0], outer_end[1], "Isolator", name, transformation=c.transformation))
        else:
            loop.connections.append(S.Connection(inner_elem, inner_conn, None, name))
            iso.connections.append(S.Connection("Loop", name, None, name))
            outer_end = (c.end_element, c.end_connector) if a_in else (c.start_element, c.start_connector)
            links.append(S.Connection("Isolator", name, outer_end[0], outer_end[1], transformation=c.transformation))
    # the bindings of the plant and the controller stay on them; the system's own bindings name them by path
    for b in top.parameter_bindings:
        if b.parameter_set is not None:
            ps = b.parameter_set
            renamed = [p if p.name.split(".")[0] not in inner_names else
                       S.Parameter("Isolator.Loop." + p.name, p.type, p.value, p.unit) for p in ps.parameters]
            b.parameter_set = S.ParameterSet(ps.name, renamed, ps.units)
            b.source = None
    new_top = S.System(top.name, components=outer, systems=[iso], connectors=list(top.connectors), connections=links,
                       parameter_bindings=list(top.parameter_bindings), annotations=list(top.annotations))
    settings = st.settings  # the stepping order names components: by path now
    order = [("Isolator.Loop." + n if n in inner_names else n) for n in (settings.order or [])] or None
    de = st.default_experiment or S.DefaultExperiment()
    keep = [a for a in de.annotations if a.type != S.COSIM_ANNOTATION_TYPE]
    de = S.DefaultExperiment(de.start_time, de.stop_time,
                             keep + [S.master_annotation(settings.step_size, settings.scheme, order)])
    nested = S.SystemStructure(st.name, new_top, units=st.units, default_experiment=de,
                               annotations=[a for a in st.annotations if a.type != S.COSIM_ANNOTATION_TYPE])
    new_top.annotations = [a for a in new_top.annotations if a.type != S.COSIM_ANNOTATION_TYPE]
    dst = out / "nested"
    shutil.copytree(src, dst)
    S.write_ssd(nested, dst / "SystemStructure.ssd")
    return dst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    from cosim import Simulation
    from stewart_cosim.system import default_ssp

    flat = Path(default_ssp())
    with tempfile.TemporaryDirectory() as tmp:
        nested = nest(flat, Path(tmp))
        names = {"flat": flat, "nested (two levels)": nested}
        best = {k: float("inf") for k in names}
        finals = {}
        for _ in range(args.repeat):
            for label, path in names.items():
                with Simulation(path, record=False, output=[]) as sim:
                    sim.initialize()
                    t0 = time.perf_counter()
                    sim.advance(args.steps)
                    best[label] = min(best[label], (time.perf_counter() - t0) / args.steps)
                    prefix = "Isolator.Loop." if "nested" in label else ""
                    finals[label] = np.array([sim.get_value(f"{prefix}plant.payload.pose[{i}]") for i in range(1, 7)]
                                             + [sim.get_value(f"{prefix}controller.leg.force[{i}]")
                                                for i in range(1, 7)])
        same = np.array_equal(finals["flat"], finals["nested (two levels)"])
        print(f"{'system':24s} {'us/step':>9s} {'x flat':>7s}")
        for label, dt in best.items():
            print(f"{label:24s} {dt * 1e6:9.2f} {dt / best['flat']:7.2f}")
        print(f"final payload pose and leg forces after {args.steps} steps: "
              f"{'identical' if same else 'DIFFERENT'} (flat vs nested)")
        return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
