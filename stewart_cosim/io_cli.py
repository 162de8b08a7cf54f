"""Subcommands ``io`` and ``plot`` of ``stewart-cosim`` (registered in :mod:`stewart_cosim.cli`).

``io`` lists what a system exchanges: every component's inputs and outputs, and the
system's own connectors, with type, unit, description and wiring
(:func:`interface_table`). ``plot`` draws a result file that ``run`` wrote (CSV or
HDF5) with the figure of ``run --plot`` (:mod:`stewart_cosim.plotting`).
"""
from __future__ import annotations

import argparse
import json
import textwrap
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

__all__ = ["interface_table", "read_result_file", "add_io", "add_plot", "add_parser"]


# --------------------------------------------------------------------------- io
def _end(element: Optional[str], connector: str) -> str:
    return f"{element}.{connector}" if element else connector


def _transformation(t) -> Optional[Dict[str, float]]:
    return None if t is None else {"factor": t.factor, "offset": t.offset}


def interface_table(ssp, parameter_set=None, start_values=None, ssd_name: Optional[str] = None) -> Dict[str, Any]:
    """Every component's inputs and outputs and the system's connectors, with their wiring.

    Parameters
    ----------
    ssp : path
        ``.ssp`` archive, SSP folder or ``.ssd`` whose FMUs are present.
    parameter_set, start_values : optional
        As for :func:`stewart_cosim.inspection.parameter_table`: they change the start
        values an unconnected input keeps.
    ssd_name : str, optional
        A non-default SSD of the package.

    Returns
    -------
    dict
        ``{"system": {...}, "connectors": {name: entry}, "components": {component:
        {"inputs": {variable: entry}, "outputs": {variable: entry}}}}``. Every entry has
        ``type``, ``unit`` (``None`` if the FMU states none), ``description``; an input
        has ``connected_to`` (``"component.variable"``, a system connector's name, or
        ``None``: unconnected, it keeps ``start``), ``transformation``
        (``{"factor", "offset"}`` of the connection, or ``None``) and ``start`` with its
        ``source``; an output has ``feeds``, the inputs it is connected to. A system
        connector has ``kind`` and, by kind, ``connected_to`` or ``feeds``. The wiring is
        the flattened system's, as the master steps it.

    Examples
    --------
    >>> t = interface_table("stewart-build/StewartIsolation.ssp")                  # doctest: +SKIP
    >>> t["components"]["plant"]["inputs"]["leg.force[1]"]["connected_to"]  # doctest: +SKIP
    'controller.leg.force[1]'
    """
    from cosim.ssp import read_ssd
    from stewart_cosim.inspection import parameter_table

    table = parameter_table(ssp, parameter_set=parameter_set, start_values=start_values, ssd_name=ssd_name,
                            causalities=("input", "output"))
    system = read_ssd(ssp, ssd_name).system
    source_of: Dict[str, Tuple[str, Any]] = {}
    readers: Dict[str, List[str]] = {}
    for c in system.connections:
        start, end = _end(c.start_element, c.start_connector), _end(c.end_element, c.end_connector)
        source_of[end] = (start, c.transformation)
        readers.setdefault(start, []).append(end)

    def wiring(name: str, causality: str) -> Dict[str, Any]:
        if causality == "input":
            start, t = source_of.get(name, (None, None))
            return {"connected_to": start, "transformation": _transformation(t)}
        return {"feeds": readers.get(name, [])}

    components: Dict[str, Any] = {}
    for comp, entries in table["components"].items():
        out: Dict[str, Dict[str, Any]] = {"inputs": {}, "outputs": {}}
        for var, e in entries.items():
            entry = {"type": e["type"], "unit": e["unit"], "description": e["description"],
                     **wiring(f"{comp}.{var}", e["causality"])}
            if e["causality"] == "input":
                entry.update(start=e["value"], source=e["source"])
            out["inputs" if e["causality"] == "input" else "outputs"][var] = entry
        components[comp] = out
    connectors: Dict[str, Any] = {}
    for k in system.connectors:
        # an input connector of the system is a source inside it, an output connector a reader
        entry = {"kind": k.kind, "type": k.type, "unit": k.unit, "description": k.description}
        entry.update(wiring(k.name, "output" if k.kind in ("input", "parameter") else "input"))
        connectors[k.name] = entry
    return {"system": table["system"], "connectors": connectors, "components": components}


def add_io(sub) -> argparse.ArgumentParser:
    from stewart_cosim.cli import EXIT_CODE_HELP, _Formatter, add_system_arguments

    p = sub.add_parser(
        "io", help="list every input and output with type, unit, description and what it is connected to",
        formatter_class=_Formatter,
        description=textwrap.dedent("""\
            List what a system (default: the default system) exchanges: every component's inputs and
            outputs, and the system's own connectors, with type, unit and description; for each
            input what feeds it (component.variable, with the connection's linear transformation) or
            "unconnected" with the start value it keeps; for each output the inputs it feeds. Read
            from the model descriptions and the SSD; nothing is simulated. `params` lists the
            parameters.

            examples:
              stewart-cosim io
              stewart-cosim io stewart-build/StewartIsolation.ssp --component plant
              stewart-cosim io --json > stewart-build/io.json"""),
        epilog=EXIT_CODE_HELP)
    add_system_arguments(p)
    p.add_argument("--json", action="store_true",
                   help='machine-readable output: {"system": {...}, "connectors": {...}, "components": {"plant": '
                        '{"inputs": {"leg.force[1]": {"type": "Real", "unit": "N", "description": ..., '
                        '"connected_to": "controller.leg.force[1]", ...}}, "outputs": {...}}, ...}}')
    p.add_argument("--component", "-c", action="append", default=[], metavar="NAME",
                   help="only this component (repeatable)")
    p.set_defaults(func=_cmd_io)
    return p


def _connection_text(e: Dict[str, Any]) -> str:
    if "feeds" in e:
        feeds = e["feeds"]
        return ("-> " + ", ".join(feeds)) if feeds else "-> (read by nothing)"
    if e["connected_to"] is None:
        start = e.get("start")
        return "unconnected" + (f" (keeps {start!r})" if start is not None else "")
    t = e["transformation"]
    via = f" x {t['factor']:g} + {t['offset']:g}" if t else ""
    return f"<- {e['connected_to']}{via}"


def _print_rows(rows: Sequence[Tuple[str, Dict[str, Any]]]) -> None:
    from stewart_cosim.cli import _say

    if not rows:
        return
    w_name = max(len(n) for n, _ in rows)
    w_type = max(len(e["type"] or "") for _, e in rows)
    w_unit = max(len(e["unit"] or "-") for _, e in rows)
    w_conn = max(len(_connection_text(e)) for _, e in rows)
    for n, e in rows:
        _say(f"    {n:<{w_name}}  {e['type'] or '':<{w_type}}  {e['unit'] or '-':<{w_unit}}  "
             f"{_connection_text(e):<{w_conn}}  {e['description'] or ''}".rstrip())


def _cmd_io(args) -> int:
    from stewart_cosim.cli import EXIT_OK, _rel, _say, open_system, select_components

    runnable, start_values = open_system(args)
    table = interface_table(runnable.path, parameter_set=args.parameter_set or None, start_values=start_values,
                            ssd_name=runnable.ssd_name)
    comps = table["components"]  # the whole system, for the summary line
    select_components(table, args.component)
    if args.json:
        print(json.dumps(table, indent=2))
        return EXIT_OK
    system = table["system"]
    n_in = sum(len(c["inputs"]) for c in comps.values())
    n_loose = sum(e["connected_to"] is None for c in comps.values() for e in c["inputs"].values())
    _say(f"system {system['name']} ({_rel(system['ssp'])}): {len(comps)} components, {n_in} inputs "
         f"({n_loose} unconnected)")
    _say("columns: name, type, unit, connection (<- its source, -> the inputs it feeds), description")
    if table["connectors"]:
        _say()
        _say(f"system connectors: {len(table['connectors'])}")
        _print_rows(list(table["connectors"].items()))
    for comp, io in table["components"].items():
        _say()
        _say(f"{comp} ({system['components'][comp]}): {len(io['inputs'])} inputs, {len(io['outputs'])} outputs")
        for kind in ("inputs", "outputs"):
            if io[kind]:
                _say(f"  {kind}")
                _print_rows(list(io[kind].items()))
    return EXIT_OK


# --------------------------------------------------------------------------- plot
def read_result_file(path) -> Tuple[np.ndarray, Dict[str, str]]:
    """A result file that ``run`` wrote: ``(structured array with a time field, {name: unit})``.

    CSV (``run``'s default: a header ``time,name,...`` and no units: ``{}``) or HDF5
    (``--hdf5``: the ``results`` dataset, units from its ``units`` attribute).

    Raises
    ------
    cosim.errors.CosimError
        The file is missing, empty, has no ``time`` column, or is HDF5 without h5py.
    """
    from cosim.errors import CosimError

    path = Path(path)
    if not path.is_file():
        raise CosimError(f"{path}: no such file (give a CSV or HDF5 file that `stewart-cosim run` wrote)")
    with open(path, "rb") as f:
        magic = f.read(8)
    if magic == b"\x89HDF\r\n\x1a\n":
        try:
            import h5py
        except ImportError:
            raise CosimError(f"{path} is HDF5: reading it needs h5py (pip install h5py)") from None
        with h5py.File(path, "r") as f:
            if "results" not in f:
                raise CosimError(f"{path}: no dataset 'results' (datasets: {', '.join(f)})")
            ds = f["results"]
            data = ds[()]
            units = [str(u) for u in ds.attrs.get("units", [])]
        names = list(data.dtype.names or ())
        unit_of = dict(zip(names, units)) if len(units) == len(names) else {}
    else:
        import csv

        with open(path, newline="", encoding="utf-8") as f:
            header = next(csv.reader(f), None)
        if not header:
            raise CosimError(f"{path} is empty")
        names = header
        values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2) if path.stat().st_size else np.zeros((0, 0))
        if values.size == 0:
            values = np.zeros((0, len(names)))
        data = np.zeros(values.shape[0], dtype=[(n, "f8") for n in names])
        for j, n in enumerate(names):
            data[n] = values[:, j]
        unit_of = {}
    if "time" not in names:
        raise CosimError(f"{path}: no 'time' column (columns: {', '.join(names[:6])}...)")
    return data, unit_of


def add_plot(sub) -> argparse.ArgumentParser:
    from stewart_cosim.cli import EXIT_CODE_HELP, _Formatter
    from stewart_cosim.system import DEFAULT_BUILD

    p = sub.add_parser(
        "plot", help="plot a result file (CSV or HDF5) that run wrote", formatter_class=_Formatter,
        description=textwrap.dedent("""\
            Plot an existing result file, the CSV (or HDF5) that `run` writes, with the figure of
            `run --plot`: one panel per component and unit, each legend beside its panel (not
            over the data), time [s] on the x axis. Units come from the HDF5 file's attributes;
            a CSV has none, so they come from the system: --ssp, else the default system if it
            is built. Without --signals: every column, at most --max-panels panels.

            examples:
              stewart-cosim plot stewart-build/results/run.csv
              stewart-cosim plot stewart-build/results/run.csv --signals 'plant.payload.pose[*]' --output pose.png
              stewart-cosim plot stewart-build/results/jacobi.h5 --signals 'controller.leg.force*'"""),
        epilog=EXIT_CODE_HELP)
    p.add_argument("file", metavar="FILE", help="a CSV or HDF5 file written by `stewart-cosim run`")
    p.add_argument("--output", "-o", metavar="PNG",
                   help="image file to write (default: FILE with the suffix .png)")
    p.add_argument("--signals", "-s", nargs="+", action="extend", default=[], metavar="PATTERN",
                   help="columns to plot: names or patterns where * is any text and ? one character "
                        "(brackets are literal: 'plant.payload.pose[*]' is pose[1] .. pose[6]); repeatable "
                        "(default: every column, at most --max-panels panels)")
    p.add_argument("--max-panels", type=int, default=6, metavar="N",
                   help="at most N panels without --signals (default: %(default)s)")
    p.add_argument("--ssp", metavar="SSP",
                   help="the system the CSV came from, for its units (default: the default system if it is "
                        "built; an HDF5 file carries its own)")
    p.add_argument("--variant", metavar="NAME", help="a system structure of --ssp (as for run)")
    p.add_argument("--build-dir", default=str(DEFAULT_BUILD), metavar="DIR",
                   help="where the default system is built (default: %(default)s)")
    p.add_argument("--title", help="figure title (default: the file's name)")
    p.set_defaults(func=_cmd_plot, set=[], parameter_set=[])
    return p


def _pattern(pattern: str):
    """A --signals pattern as a regular expression: ``*`` any text, ``?`` one character, brackets literal."""
    import re

    return re.compile("".join(".*" if ch == "*" else "." if ch == "?" else re.escape(ch) for ch in pattern) + r"\Z")


def _match(names: Sequence[str], patterns: Sequence[str]) -> List[str]:
    """Columns matching any pattern, in file order."""
    compiled = [_pattern(p) for p in patterns]
    return [n for n in names if any(c.match(n) for c in compiled)]


def _units_from_system(args, names: Sequence[str]) -> Dict[str, str]:
    """Units of the CSV's columns from the system's model descriptions (``{}`` if they do not fit).

    The system: ``--ssp``, else the default system if it is built (BUILD_DIR/StewartIsolation.ssp);
    plotting never builds it.
    """
    import sys

    from cosim.errors import CosimError
    from stewart_cosim.build import BuildError
    from stewart_cosim.system import PACKAGE_NAME

    if args.ssp is None and not (Path(args.build_dir) / PACKAGE_NAME).exists():
        print("note: no units (a CSV has none; --ssp SYSTEM takes them from the system)", file=sys.stderr)
        return {}
    try:
        from stewart_cosim.cli import open_system

        runnable, _ = open_system(args)
        table = interface_table(runnable.path, ssd_name=runnable.ssd_name)
    except (CosimError, BuildError) as e:
        print(f"note: no units (the system could not be read: {str(e).splitlines()[0]})", file=sys.stderr)
        return {}
    units: Dict[str, str] = {}
    for comp, io in table["components"].items():
        for kind in ("inputs", "outputs"):
            for var, e in io[kind].items():
                units[f"{comp}.{var}"] = e["unit"] or ""
    for k, e in table["connectors"].items():
        units[k] = e["unit"] or ""
    if not any(n in units for n in names):
        print(f"note: no units (the columns are not variables of {_rel_path(runnable.path)})", file=sys.stderr)
        return {}
    return units


def _rel_path(path) -> str:
    from stewart_cosim.cli import _rel

    return _rel(path)


def _cmd_plot(args) -> int:
    from stewart_cosim.cli import EXIT_OK, UsageError, _rel, _say
    from stewart_cosim.plotting import default_signals, plot_signals

    data, units = read_result_file(args.file)
    names = [n for n in data.dtype.names if n != "time"]
    if args.signals:
        picked = _match(names, args.signals)
        if not picked:
            from cosim.errors import close_matches

            hint = close_matches(args.signals[0], names)
            raise UsageError(f"--signals {' '.join(args.signals)}: no column matches (the file has {len(names)}: "
                             f"{', '.join(names[:4])}, ...)" + (f"; did you mean {hint[0]!r}?" if hint else ""))
    else:
        picked = names
    if not picked:
        raise UsageError(f"{args.file} has no columns besides time")
    if not units:
        units = _units_from_system(args, picked)
    if not args.signals:
        picked = default_signals(picked, units, args.max_panels)
    if len(data) == 0:
        raise UsageError(f"{args.file} has no rows to plot")
    out = Path(args.output) if args.output else Path(args.file).with_suffix(".png")
    plot_signals(data, picked, {n: units.get(n, "") for n in picked}, out,
                 title=args.title or f"{Path(args.file).name}: {len(data)} rows, t = {data['time'][0]:g} .. "
                                     f"{data['time'][-1]:g} s")
    _say(f"plot        {_rel(out)}  ({len(picked)} signals from {_rel(args.file)})")
    return EXIT_OK


def add_parser(sub):
    """Register ``io`` and ``plot`` (for :data:`stewart_cosim.cli.COMMAND_MODULES`)."""
    add_io(sub)
    return add_plot(sub)
