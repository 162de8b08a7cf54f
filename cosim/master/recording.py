"""Observers: record what the master exchanges, apart from the stepping (libcosim style).

The master keeps every exchanged value in one float64 array, the *bus*, whose
layout (:class:`BusLayout`) names each slot ``"component.variable"``. After
initialization and after every communication step it calls each observer with
the step index ``k``, the time ``t_k`` and the bus. Observers copy what they need;
they never call an FMU.

Three recorders are provided:

- :class:`MemoryRecorder`: a preallocated in-memory table, returned as a numpy
  structured array with a ``time`` field plus one field per variable, like
  :func:`fmpy.simulate_fmu` returns.
- :class:`CSVRecorder`: streams rows to a CSV file in chunks, every value written
  with the shortest text that reads back to the same double (``repr``'s text,
  formatted in C: :mod:`cosim.master.csv_text`).
- :class:`HDF5Recorder`: streams rows to a chunked, resizable compound HDF5
  dataset (needs :mod:`h5py`).

All take ``variables`` (default: every output of every component) and
``decimation`` (record every n-th communication point, counted from the start
time; the start row is always recorded).

The two streaming recorders buffer ``chunk_rows`` rows and write them at once,
and flush at the end of every run of steps and when the simulation ends, also by
an error. A crash of the process itself (an FMU run in process that segfaults or
calls ``exit()``) loses what is still buffered: with ``durable=True`` every row is
handed to the operating system as soon as its step is complete (CSV: one write per
row; HDF5: the dataset grown and the file flushed per row), so the file holds
every row up to the last completed step whatever happens to the process. No
``fsync``: the rows survive the process, not a power cut. The cost per row is in
``benchmarks/README.md``; the default stays buffered.
"""
from __future__ import annotations

import csv
import io
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from cosim.errors import close_matches

__all__ = ["BusLayout", "Observer", "MemoryRecorder", "CSVRecorder", "HDF5Recorder", "structured_dtype"]

_log = logging.getLogger("cosim.master.recording")

_NUMPY_TYPE = {"Real": np.float64, "Integer": np.int32, "Enumeration": np.int32, "Boolean": np.bool_}


@dataclass
class BusLayout:
    """Names, types and units of the bus slots.

    Attributes
    ----------
    names : list of str
        Slot names, ``"component.variable"`` (system connectors: the bare name).
    types : list of str
        FMI type per slot (``Real``, ``Integer``, ``Boolean``).
    units : list of str or None
        Unit per slot, if known.
    default : list of str
        Names recorded when an observer asks for nothing specific (all outputs).
    aliases : dict
        Extra names that refer to an existing slot (system output connectors).
    """

    names: List[str] = field(default_factory=list)
    types: List[str] = field(default_factory=list)
    units: List[Optional[str]] = field(default_factory=list)
    default: List[str] = field(default_factory=list)
    aliases: Dict[str, int] = field(default_factory=dict)

    def __post_init__(self):
        self._index = {n: i for i, n in enumerate(self.names)}

    def add(self, name: str, type_: str, unit: Optional[str] = None) -> int:
        """Append a slot; returns its index."""
        self.names.append(name)
        self.types.append(type_)
        self.units.append(unit)
        self._index[name] = len(self.names) - 1
        return len(self.names) - 1

    def index(self, name: str) -> int:
        """Slot index of a name.

        Raises
        ------
        KeyError
            If the name is not on the bus; the message lists close matches.
        """
        i = self._index.get(name)
        if i is None:
            i = self.aliases.get(name)
        if i is None:
            hint = close_matches(name, list(self._index) + list(self.aliases))
            raise KeyError(f"{name!r} is not recorded on the bus"
                           + (f"; did you mean {', '.join(map(repr, hint))}?" if hint else
                              " (names are 'component.variable')"))
        return i

    def __contains__(self, name: str) -> bool:
        return name in self._index or name in self.aliases

    def type_of(self, name: str) -> str:
        """FMI type of a recorded name."""
        return self.types[self.index(name)]

    def __len__(self) -> int:
        return len(self.names)


def structured_dtype(layout: BusLayout, names: Sequence[str]) -> np.dtype:
    """The structured dtype ``[("time", f8), (name, f8|i4|?), ...]`` for recorded names."""
    return np.dtype([("time", np.float64)] + [(n, _NUMPY_TYPE.get(layout.type_of(n), np.float64)) for n in names])


class Observer:
    """Base class of observers; every hook is optional.

    The master calls, in this order: :meth:`requested_variables` (before
    initialization, to put non-output variables on the bus), :meth:`attach` (once
    the bus layout is known), :meth:`simulation_initialized` (values at the start
    time, step 0), :meth:`reserve` (before each run of steps),
    :meth:`step_complete` (after each communication step),
    :meth:`simulation_terminated` (once, when an FMU ended the run inside a step
    and said the time it reached), :meth:`flush` (after each run of steps), :meth:`simulation_reset` (on :meth:`Simulation.reset`) and
    :meth:`close` (when the simulation ends, also on error).
    """

    def requested_variables(self) -> Sequence[str]:
        """Names the observer needs on the bus (beyond the outputs, which are always there)."""
        return ()

    def attach(self, layout: BusLayout) -> None:
        """Resolve names to bus slots."""

    def simulation_initialized(self, step_index: int, time: float, bus: np.ndarray) -> None:
        """Values after initialization, at the start time."""

    def reserve(self, n_steps: int) -> None:
        """Hint: ``n_steps`` more steps are about to be taken."""

    #: :meth:`step_complete` is needed only at steps whose index is a multiple of this
    #: (the recorders' decimation); the compiled kernel then copies out only those
    step_stride: int = 1

    def step_complete(self, step_index: int, time: float, bus: np.ndarray) -> None:
        """Values at communication point ``step_index`` (time ``time``).

        ``bus`` is valid during the call only: keep a copy of what is needed later.
        """

    def steps_complete(self, step_indices: np.ndarray, times: np.ndarray, rows: np.ndarray) -> None:
        """A block of communication points at once: ``rows[i]`` is the bus at ``step_indices[i]``.

        The compiled stepping kernel hands the bus over in blocks (only at steps that
        are multiples of the observers' :attr:`step_stride`; row by row, each as its step
        completes, when an observer has a true ``durable`` attribute); the default calls
        :meth:`step_complete` for each row, in order. Override it to take a block in
        one go.
        """
        for k, t, row in zip(step_indices.tolist(), times.tolist(), rows):
            self.step_complete(k, t, row)

    def simulation_terminated(self, time: float, bus: np.ndarray) -> None:
        """An FMU ended the run inside a step and reached ``time`` (off the grid, after the
        last communication point): the values then, the run's last row. Its outputs are
        read after the discarded step; the other components' are those the bus holds.
        Recorders keep the row whatever their decimation, as fmpy's ``simulate_fmu`` does."""

    def flush(self) -> None:
        """Write out buffered data."""

    def simulation_reset(self) -> None:
        """The simulation was reset to its start time."""

    def close(self) -> None:
        """The simulation ended (normally or by an error): release resources."""


class _TableObserver(Observer):
    """Common part of the recorders: variable selection, decimation, row copies."""

    def __init__(self, variables: Optional[Sequence[str]] = None, decimation: int = 1):
        if int(decimation) < 1:
            raise ValueError(f"decimation must be a positive integer, not {decimation!r}")
        self.variables = list(variables) if variables is not None else None
        self.decimation = self.step_stride = int(decimation)
        self.layout: Optional[BusLayout] = None
        self.names: List[str] = []
        self._idx = np.zeros(0, dtype=np.intp)

    def requested_variables(self) -> Sequence[str]:
        return self.variables or ()

    def attach(self, layout: BusLayout) -> None:
        self.layout = layout
        self.names = list(self.variables) if self.variables is not None else list(layout.default)
        self._idx = np.array([layout.index(n) for n in self.names], dtype=np.intp)
        self.dtype = structured_dtype(layout, self.names)


class MemoryRecorder(_TableObserver):
    """Record into memory; :meth:`result` returns a structured array.

    Parameters
    ----------
    variables : sequence of str, optional
        Names to record (default: all outputs of all components).
    decimation : int, optional
        Record every ``decimation``-th communication point (default 1: all).
    capacity : int, optional
        Initial number of rows; the master reserves the rest before each run of
        steps, so nothing is allocated while stepping.

    Examples
    --------
    >>> rec = MemoryRecorder(["plant.payload.pose[1]"], decimation=10)   # doctest: +SKIP
    >>> sim = Simulation("stewart-build/stewart.ssp", recorders=[rec])           # doctest: +SKIP
    >>> sim.step_until(1.0); rec.result()["time"][-1]                    # doctest: +SKIP
    1.0
    """

    def __init__(self, variables: Optional[Sequence[str]] = None, decimation: int = 1, capacity: int = 1024):
        super().__init__(variables, decimation)
        self._capacity = max(int(capacity), 1)
        self._rows = 0
        self._time = np.zeros(0)
        self._data = np.zeros((0, 0))

    def attach(self, layout: BusLayout) -> None:
        super().attach(layout)
        self._time = np.zeros(self._capacity)
        self._data = np.zeros((self._capacity, len(self.names)))
        self._rows = 0

    def _grow(self, rows: int) -> None:
        if rows <= self._time.shape[0]:
            return
        cap = max(rows, 2 * self._time.shape[0], 16)
        t, d = np.zeros(cap), np.zeros((cap, len(self.names)))
        t[:self._rows] = self._time[:self._rows]
        d[:self._rows] = self._data[:self._rows]
        self._time, self._data = t, d

    def reserve(self, n_steps: int) -> None:
        self._grow(self._rows + n_steps // self.decimation + 1)

    def simulation_initialized(self, step_index, time, bus) -> None:
        self.step_complete(step_index, time, bus)  # step 0 is always recorded (0 % decimation == 0)

    def step_complete(self, step_index, time, bus) -> None:
        if step_index % self.decimation == 0:
            r = self._rows
            if r >= self._time.shape[0]:
                self._grow(r + 1)
            self._time[r] = time
            bus.take(self._idx, out=self._data[r], mode="clip")
            self._rows = r + 1

    def simulation_terminated(self, time, bus) -> None:
        self.step_complete(0, time, bus)  # index 0: kept whatever the decimation

    def steps_complete(self, step_indices, times, rows) -> None:
        if self.decimation == 1:
            pick = slice(None)
        else:
            pick = np.flatnonzero(step_indices % self.decimation == 0)
        t = times[pick]
        m = len(t)
        if not m:
            return
        r = self._rows
        if r + m > self._time.shape[0]:
            self._grow(r + m)
        self._time[r:r + m] = t
        np.take(rows[pick], self._idx, axis=1, out=self._data[r:r + m], mode="clip")
        self._rows = r + m

    def simulation_reset(self) -> None:
        self._rows = 0

    def __len__(self) -> int:
        return self._rows

    def result(self) -> np.ndarray:
        """The recorded rows as a structured array (``time`` plus one field per variable)."""
        out = np.zeros(self._rows, dtype=self.dtype if self.layout is not None else np.dtype([("time", "f8")]))
        if self.layout is None:
            return out
        out["time"] = self._time[:self._rows]
        for j, n in enumerate(self.names):
            out[n] = self._data[:self._rows, j]
        return out


class _StreamingRecorder(_TableObserver):
    """Buffer rows in a preallocated chunk and hand full chunks to :meth:`_write`."""

    def __init__(self, path, variables=None, decimation=1, chunk_rows=4096, durable=False):
        super().__init__(variables, decimation)
        self.path = Path(path)
        self.chunk_rows = max(int(chunk_rows), 1)
        self.durable = bool(durable)
        self._buf = np.zeros((0, 0))
        self._n = 0
        self.rows_written = 0
        self.closed = False

    def attach(self, layout: BusLayout) -> None:
        if self.closed:  # a finished file is never reopened (and so never overwritten)
            return
        super().attach(layout)
        self._buf = np.zeros((self.chunk_rows, 1 + len(self.names)))
        self._n = 0
        self._open()

    def _push(self, time: float, bus: np.ndarray) -> None:
        if self.closed:
            return
        row = self._buf[self._n]
        row[0] = time
        bus.take(self._idx, out=row[1:], mode="clip")
        self._n += 1
        if self._n == self.chunk_rows or self.durable:
            self._write(self._buf[:self._n])
            self.rows_written += self._n
            self._n = 0
            if self.durable:
                self._flush_file()

    def simulation_initialized(self, step_index, time, bus) -> None:
        self._push(time, bus)

    def step_complete(self, step_index, time, bus) -> None:
        if step_index % self.decimation == 0:
            self._push(time, bus)

    def simulation_terminated(self, time, bus) -> None:
        self._push(time, bus)

    def steps_complete(self, step_indices, times, rows) -> None:
        if self.closed:
            return
        if self.durable:  # row by row, each handed to the OS as it comes
            super().steps_complete(step_indices, times, rows)
            return
        pick = slice(None) if self.decimation == 1 else np.flatnonzero(step_indices % self.decimation == 0)
        t, picked = times[pick], rows[pick]
        i, m = 0, len(t)
        while i < m:
            r = min(m - i, self.chunk_rows - self._n)
            dst = self._buf[self._n:self._n + r]
            dst[:, 0] = t[i:i + r]
            np.take(picked[i:i + r], self._idx, axis=1, out=dst[:, 1:], mode="clip")
            self._n += r
            i += r
            if self._n == self.chunk_rows:
                self._write(self._buf[:self._n])
                self.rows_written += self._n
                self._n = 0

    def flush(self) -> None:
        if self.closed or self.layout is None:
            return
        if self._n:
            self._write(self._buf[:self._n])
            self.rows_written += self._n
            self._n = 0
        self._flush_file()

    def simulation_reset(self) -> None:
        if not self.closed:
            _log.warning("%s closed at reset; attach a new recorder to record the next run", self.path)
        self.close()

    def close(self) -> None:
        if self.closed or self.layout is None:
            self.closed = True
            return
        try:
            self.flush()
        finally:
            self._close_file()
            self.closed = True

    # to implement
    def _open(self) -> None: ...
    def _write(self, block: np.ndarray) -> None: ...
    def _flush_file(self) -> None: ...
    def _close_file(self) -> None: ...


class CSVRecorder(_StreamingRecorder):
    """Stream the results to a CSV file.

    The header row is ``time`` followed by the variable names; Real values are
    written with the shortest decimal text that reads back to the same double
    (``repr``'s: full precision, no noise digits; formatted in C by
    :mod:`cosim.master.csv_text`, in Python where no C compiler is found), Integer
    and Boolean values as integers. Rows are buffered and written ``chunk_rows`` at
    a time.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file (its folder is created).
    variables : sequence of str, optional
        Names to record (default: all outputs).
    decimation : int, optional
        Record every ``decimation``-th communication point.
    chunk_rows : int, optional
        Rows per write.
    delimiter : str, optional
        Field separator (default ``","``).
    durable : bool, optional
        Write every row through to the operating system when its step completes, so
        that a crash of the process keeps every completed row (see the module's
        notes; default False: rows are written ``chunk_rows`` at a time).
    """

    #: ``False``: format in Python (``repr``) even where the C formatter is available (benchmarks, tests)
    _use_c: Optional[bool] = None

    def __init__(self, path, variables=None, decimation=1, chunk_rows=4096, delimiter=",", durable=False):
        super().__init__(path, variables, decimation, chunk_rows, durable)
        self.delimiter = delimiter
        self._file: Optional[io.BufferedIOBase] = None

    def _open(self) -> None:
        from cosim.master.csv_text import BlockFormatter

        self.path.parent.mkdir(parents=True, exist_ok=True)
        header = io.StringIO()
        csv.writer(header, delimiter=self.delimiter, lineterminator="\n").writerow(["time"] + self.names)
        self._file = open(self.path, "wb")
        self._file.write(header.getvalue().encode("utf-8"))
        if self.durable:
            self._file.flush()
        int_cols = [j + 1 for j, n in enumerate(self.names) if self.layout.type_of(n) != "Real"]
        self._format = BlockFormatter(1 + len(self.names), int_cols, self.delimiter, use_c=self._use_c)

    def _write(self, block: np.ndarray) -> None:
        self._file.write(self._format(block))

    def _flush_file(self) -> None:
        self._file.flush()

    def _close_file(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


class HDF5Recorder(_StreamingRecorder):
    """Stream the results to a chunked, resizable HDF5 dataset (compound dtype).

    The dataset's fields are those of :meth:`MemoryRecorder.result`; attributes
    hold the units (``units``, one string per field, ``""`` if unknown).

    Parameters
    ----------
    path : str or os.PathLike
        The HDF5 file (created or overwritten).
    variables : sequence of str, optional
        Names to record (default: all outputs).
    decimation : int, optional
        Record every ``decimation``-th communication point.
    chunk_rows : int, optional
        Rows per HDF5 chunk and per write.
    dataset : str, optional
        Dataset name (default ``"results"``).
    compression : str or None, optional
        h5py compression filter, e.g. ``"gzip"``.
    durable : bool, optional
        Grow the dataset and flush the file after every row, so that a crash of the
        process leaves a readable file with every completed row (default False).
    """

    def __init__(self, path, variables=None, decimation=1, chunk_rows=4096, dataset="results", compression=None,
                 durable=False):
        try:
            import h5py  # noqa: F401
        except ImportError as e:  # pragma: no cover
            raise ImportError("HDF5Recorder needs h5py: pip install h5py (or stewart-cosim[hdf5])") from e
        super().__init__(path, variables, decimation, chunk_rows, durable)
        self.dataset_name = dataset
        self.compression = compression
        self._h5 = None
        self._ds = None

    def _open(self) -> None:
        import h5py

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._h5 = h5py.File(self.path, "w")
        self._ds = self._h5.create_dataset(self.dataset_name, shape=(0,), maxshape=(None,), dtype=self.dtype,
                                           chunks=(self.chunk_rows,), compression=self.compression)
        self._ds.attrs["units"] = ["s"] + [self.layout.units[self.layout.index(n)] or "" for n in self.names]
        self._rec = np.zeros(self.chunk_rows, dtype=self.dtype)
        if self.durable:
            self._h5.flush()

    def _write(self, block: np.ndarray) -> None:
        m = block.shape[0]
        rec = self._rec[:m]
        for j, name in enumerate(self.dtype.names):
            rec[name] = block[:, j]
        n0 = self._ds.shape[0]
        self._ds.resize((n0 + m,))
        self._ds[n0:n0 + m] = rec

    def _flush_file(self) -> None:
        self._h5.flush()

    def _close_file(self) -> None:
        if self._h5 is not None:
            self._h5.close()
            self._h5 = None
