"""The time-series figure of ``run --plot`` and ``plot``: signals grouped by component and unit.

One panel per (component, unit) in the order the signals come, the time [s] on a
shared x axis, each panel's legend to the right of the axes (never over the data,
whatever the curves do), Agg backend (no display needed).
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

__all__ = ["group_key", "group_signals", "default_signals", "signals_figure", "plot_signals"]

#: legend entries per column; more make a second column
LEGEND_ROWS = 8


def group_key(name: str, units: Mapping[str, str]) -> Tuple[str, str]:
    """``(component, unit)`` of a signal (component: the part before the first dot, ``""`` if none)."""
    return (name.split(".", 1)[0] if "." in name else "", units.get(name) or "")


def group_signals(names: Sequence[str], units: Mapping[str, str]) -> Dict[Tuple[str, str], List[str]]:
    """``{(component, unit): [names]}`` in the order of ``names``."""
    groups: Dict[Tuple[str, str], List[str]] = {}
    for n in names:
        groups.setdefault(group_key(n, units), []).append(n)
    return groups


def default_signals(names: Sequence[str], units: Mapping[str, str], max_panels: int = 6) -> List[str]:
    """The signals of the first ``max_panels`` panels (all of ``names`` if they fit)."""
    keep = set(list(group_signals(names, units))[:max(int(max_panels), 1)])
    return [n for n in names if group_key(n, units) in keep]


def signals_figure(data: np.ndarray, names: Sequence[str], units: Mapping[str, str], title: Optional[str] = None):
    """The figure of :func:`plot_signals`, not saved (a :class:`matplotlib.figure.Figure`; Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = group_signals(names, units)
    fig, axes = plt.subplots(len(groups), 1, sharex=True, figsize=(10, 2.4 * len(groups) + 0.8), squeeze=False)
    t = data["time"]
    for ax, ((comp, unit), group) in zip(axes[:, 0], groups.items()):
        for i, n in enumerate(group):
            label = n[len(comp) + 1:] if comp else n
            # past the colour cycle's 10 colours the line style tells the curves apart
            ax.plot(t, np.asarray(data[n], dtype=float), label=label, lw=1, ls=("-", "--", ":", "-.")[i // 10 % 4])
        ax.set_ylabel(f"{comp or 'value'}\n[{unit or '-'}]")
        ax.grid(True, alpha=0.3)
        # beside the axes, not over them: a legend inside sits on some peak whatever its corner
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False,
                  ncol=1 + (len(group) - 1) // LEGEND_ROWS)
    axes[-1, 0].set_xlabel("time [s]")
    if len(t):
        axes[-1, 0].set_xlim(t[0], t[-1])
    if title:
        axes[0, 0].set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def plot_signals(data: np.ndarray, names: Sequence[str], units: Mapping[str, str], path, title: Optional[str] = None,
                 dpi: int = 120) -> Path:
    """Plot ``data[name]`` over ``data["time"]`` for ``names`` into the image file ``path``.

    Parameters
    ----------
    data : numpy structured array
        A ``time`` field [s] and one field per name (as :meth:`cosim.MemoryRecorder.result`
        returns and :func:`stewart_cosim.io_cli.read_result_file` reads).
    names : sequence of str
        The signals, ``component.variable``.
    units : mapping
        ``{name: unit}`` (``""`` or missing: no unit).
    path : path
        The image file (its folder is created); the format follows the suffix.
    title : str, optional
        Above the first panel.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    import matplotlib.pyplot as plt

    fig = signals_figure(data, names, units, title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")  # "tight": the legends beside the axes are kept
    plt.close(fig)
    return path
