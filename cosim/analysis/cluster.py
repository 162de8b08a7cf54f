"""Independent co-simulations on Dask: a local cluster or a running scheduler, the system shipped along.

:func:`cosim.analysis.frequency.parallel_map` (which ``stepped_sine``, ``reproduce`` and
``regress`` use) hands its Dask case to :func:`dask_map`. The points it runs name
their system by a path (a field ``ssp`` of the callable or of each item), and a path
means nothing on a worker that was started in another folder or on another machine.
So the package travels with the work:

1. **On the client**, :func:`ship` reads the package once: an ``.ssp`` archive as it
   is; an SSP folder or an ``.ssd`` file whose FMUs are all present is packed first
   (:func:`cosim.ssp.pack_folder`; a variant ``.ssd`` becomes the archive's
   ``SystemStructure.ssd``). The archive's SHA-256 names it. Its bytes go to the
   cluster once per run in a Dask *worker plugin* (``client.register_plugin``): the
   scheduler holds it and hands it to every worker, once each, both those running
   now and any that joins later (a replacement for a dead one). Scattered data
   (``client.scatter(..., broadcast=True)``) would not survive a worker's death:
   Dask's memory manager trims the broadcast copies to one, and the scheduler
   reports that copy lost with its worker, cancelling every point that needs it
   (seen in ``tests/system/test_cluster.py``). The plugin is removed when the run ends.
2. **Every task** is ``_run_point(fn, item, shipped)``, with the small
   :class:`ShippedSSP` (hash, size, file name, the client's path, the plugin's name):
   no bytes per task.
3. **On the worker**, the plugin's set-up writes the archive into a cache keyed by
   the hash, ``<worker local directory>/stewart-cosim-ssp/<sha256>/<file name>``
   (a temporary file, then ``os.replace``: a point that reads it sees all of it or
   nothing; Dask removes the worker's local directory when the worker closes). The
   task's :func:`materialize` finds it there (or writes it from the plugin's bytes),
   and checks, once per worker process, that the worker can run it: its stewart-cosim
   version is the client's, every FMU has a binary for the worker's platform. Then the
   point's ``ssp`` field is replaced by the cached path and the point runs as it would
   locally, so the numbers are the local run's.

What a worker needs: stewart-cosim installed (the same version; it brings fmpy, numpy
and scipy, the Python FMUs' run-time packages of ``resources/requirements.txt``) and
the client's platform, because the FMUs carry binaries compiled where they were
built (``binaries/linux64`` here). The Python FMUs' FMI binary runs a Python host's
own interpreter (a Dask worker is one) through CPython's stable ABI, so the worker's
Python version need not be the one recorded in the FMU's ``resources/pyfmu.cfg``,
which is read only by hosts without Python. The native FMUs need libc and libm alone.

Failures: a scheduler that cannot be reached within :data:`CONNECT_TIMEOUT`, a
cluster without workers for :data:`NO_WORKERS_TIMEOUT`, and points lost with their
workers more often than the scheduler retries them (``KilledWorker``) raise
:class:`ClusterError`, which names the address and the points that did not finish.
A point whose worker dies is run again on another worker by Dask itself. An error of
a point's own (an FMI call failed) is raised as it would be in a serial run.
"""
from __future__ import annotations

import dataclasses
import hashlib
import logging
import os
import tempfile
import time
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from cosim.analysis.progress import progress_bar
from cosim.errors import CosimError, SSPError

__all__ = ["ClusterError", "ShippedSSP", "connect", "ship", "materialize", "dask_map", "CONNECT_TIMEOUT",
           "NO_WORKERS_TIMEOUT"]

#: seconds to reach a scheduler before giving up
CONNECT_TIMEOUT = 10.0
#: seconds a cluster may have no workers while points wait, before giving up
NO_WORKERS_TIMEOUT = 60.0
#: folder of the archive cache inside a worker's local directory
CACHE_FOLDER = "stewart-cosim-ssp"
#: the Dask keys of the points: ``cosim-point-<run>-<index of the item>``
TASK_PREFIX = "cosim-point"

def _how_to_start(address: str) -> str:
    return (f"start one with `dask scheduler` and its workers with `dask worker {address} --nthreads 1` (each in "
            "an environment with stewart-cosim installed), check the address and port, or leave out --scheduler "
            "to run on the cores of this machine (--serial: in this process)")


class ClusterError(CosimError):
    """The Dask cluster could not run the work: unreachable, no workers, or points lost with their workers.

    Attributes
    ----------
    address : str or None
        The scheduler's address.
    failed : list of str
        The points that did not finish (their labels), empty when nothing ran.
    """

    def __init__(self, message: str, *, address: Optional[str] = None, failed: Sequence[str] = ()):
        super().__init__(message)
        self.address = address
        self.failed = list(failed)


# --------------------------------------------------------------------------- connecting
#: the loggers of distributed that log a lost scheduler connection with its traceback
_NOISY_LOGGERS = ("distributed.client", "distributed.utils", "distributed.core", "distributed.comm",
                  "distributed.batched")


class _NoTraceback:
    """A logging filter that keeps a record's message and drops its traceback."""

    def filter(self, record) -> bool:
        record.exc_info, record.exc_text, record.stack_info = None, None, None
        return True


def _quiet_tracebacks() -> Callable[[], None]:
    """Unless distributed logs at INFO (``--verbose``), its records about a lost scheduler keep
    their one line and lose their traceback: the run reports the loss itself, in one paragraph
    naming the points. Returns the function that removes the filter."""
    import logging

    if logging.getLogger("distributed").getEffectiveLevel() <= logging.INFO:
        return lambda: None
    f = _NoTraceback()
    loggers = [logging.getLogger(name) for name in _NOISY_LOGGERS]
    for lg in loggers:
        lg.addFilter(f)

    def remove() -> None:
        for lg in loggers:
            lg.removeFilter(f)

    return remove


_log = logging.getLogger(__name__)

#: whether the local cluster's dashboard address was logged (once per process)
_DASHBOARD_SAID = False


def connect(cluster) -> Tuple[Any, Callable[[], None]]:
    """A ``dask.distributed.Client`` for ``cluster`` and a function that closes what was opened here.

    Parameters
    ----------
    cluster : "local", int, str or dask.distributed.Client
        ``"local"`` or an int: a ``LocalCluster`` of that many process workers
        (``"local"``: one per core), one thread each. Another string: the address of
        a running scheduler (``tcp://host:8786``; ``host:8786`` means tcp). A
        ``Client``: used as is (and not closed).

    Raises
    ------
    ClusterError
        The scheduler cannot be reached within :data:`CONNECT_TIMEOUT` seconds.
    """
    import logging

    from dask.distributed import Client, LocalCluster

    if isinstance(cluster, Client):
        return cluster, lambda: None
    if isinstance(cluster, str) and cluster != "local":
        quiet = _quiet_tracebacks()
        try:
            client = Client(cluster, timeout=CONNECT_TIMEOUT)
        except Exception as e:  # OSError (refused, timed out), ValueError (scheme), garbage from a non-Dask port
            if isinstance(e, (OSError, ValueError)):
                reason = f"{type(e).__name__}: {str(e).strip()}"
            else:
                reason = f"the port did not answer as a Dask scheduler does: {type(e).__name__}"
            quiet()
            raise ClusterError(f"cannot reach the Dask scheduler at {cluster} ({reason}); {_how_to_start(cluster)}",
                               address=cluster) from None

        def close_remote() -> None:
            try:
                client.close()
            finally:
                quiet()

        return client, close_remote
    n = (os.cpu_count() or 1) if cluster == "local" else int(cluster)
    # one BLAS thread per worker: the workers are the parallelism (OpenBLAS threads inside
    # the FMUs only add CPU time); the spawned workers read this at their numpy import
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    # dashboard_address=None is Dask's default, port 8787: with another cluster running, each
    # LocalCluster (frf and regress start one per curve) warned "Port 8787 is already in use";
    # ":0" takes a free port without a word, and its address is logged once per process
    local = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                         silence_logs=logging.WARNING)
    client = Client(local)
    global _DASHBOARD_SAID
    if not _DASHBOARD_SAID:
        _DASHBOARD_SAID = True
        _log.info("Dask dashboard of the local cluster: %s", client.dashboard_link)

    def close() -> None:
        client.close()
        local.close()

    return client, close


# --------------------------------------------------------------------------- shipping
@dataclass(frozen=True)
class ShippedSSP:
    """What a task knows of the package it runs: enough to find it on its worker.

    Attributes
    ----------
    sha256 : str
        The archive's SHA-256 (hex), the cache key.
    size : int
        Its size [bytes].
    name : str
        Its file name (kept in the cached path, so messages from the worker name it).
    origin : str
        The path the client's points name (replaced by the cached path on the worker).
    version : str
        The client's stewart-cosim version (a worker with another refuses to run).
    plugin : str
        The name of the worker plugin that carries the bytes (one per run).
    """

    sha256: str
    size: int
    name: str
    origin: str
    version: str
    plugin: str


def _archive_bytes(ssp: str) -> Tuple[bytes, str]:
    """The package at ``ssp`` as archive bytes, and the archive's file name (folders and .ssd files packed)."""
    from cosim.ssp import pack_folder

    p = Path(ssp)
    if p.is_file() and p.suffix.lower() != ".ssd":
        return p.read_bytes(), p.name
    if not p.exists():
        raise SSPError("no such SSP file or folder to send to the Dask workers", file=str(p))
    folder, ssd_name = (p.parent, p.name) if p.is_file() else (p, None)
    name = (folder.resolve().name if ssd_name is None else f"{folder.resolve().name}_{Path(ssd_name).stem}") + ".ssp"
    with tempfile.TemporaryDirectory(prefix="cosim-ship-") as tmp:
        # every FMU is in the folder (an application packs the FMUs it builds before shipping): nothing to add
        archive = pack_folder(folder, Path(tmp) / name, {}, ssd_name)
        return archive.read_bytes(), name


class _ArchivePlugin:
    """A Dask worker plugin that carries the archive and writes it into each worker's cache at set-up.

    (Made a ``distributed.WorkerPlugin`` by :func:`_plugin_class`, so that importing this module does
    not import Dask.)
    """

    def __init__(self, shipped: ShippedSSP, data: bytes):
        self.shipped = shipped
        self.data = data
        self.name = shipped.plugin

    def setup(self, worker) -> None:
        _write_cached(Path(worker.local_directory) / CACHE_FOLDER, self.shipped, self.data)


_PLUGIN_CLASS = None


def _plugin_class():
    global _PLUGIN_CLASS
    if _PLUGIN_CLASS is None:
        from distributed.diagnostics.plugin import WorkerPlugin

        _PLUGIN_CLASS = type("ArchivePlugin", (_ArchivePlugin, WorkerPlugin), {"__module__": __name__})
    return _PLUGIN_CLASS


def __getattr__(name: str):
    """``cosim.analysis.cluster.ArchivePlugin`` made on first use (a worker unpickling the plugin asks for it)."""
    if name == "ArchivePlugin":
        return _plugin_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def ship(client, ssp) -> Tuple[ShippedSSP, Callable[[], None]]:
    """Send the package at ``ssp`` to every worker of ``client`` (and to any that joins later).

    An SSP folder or an ``.ssd`` file is packed into an archive first. The bytes travel in
    a worker plugin, which the scheduler keeps and hands to every worker when it joins
    (scattered data would not do: Dask keeps a single replica of it, which dies with its
    worker). Returns the archive's description and a function that unregisters the plugin.

    Raises
    ------
    ClusterError
        A worker cannot take the plugin (e.g. stewart-cosim is not installed there).
    """
    from cosim import __version__

    data, name = _archive_bytes(str(ssp))
    sha = hashlib.sha256(data).hexdigest()
    shipped = ShippedSSP(sha, len(data), name, str(ssp), __version__, f"stewart-cosim-ssp-{uuid.uuid4().hex[:12]}")
    try:
        client.register_plugin(_plugin_class()(shipped, data), name=shipped.plugin)
    except Exception as e:
        raise ClusterError(f"cannot send {name} to the Dask workers ({type(e).__name__}: {e}); every worker needs "
                           "stewart-cosim installed, the client's version") from None

    def unregister() -> None:
        try:
            client.unregister_worker_plugin(shipped.plugin)
        except Exception:  # the scheduler is gone: nothing left to clean
            pass

    return shipped, unregister


def _write_cached(folder: Path, shipped: ShippedSSP, data: bytes) -> Path:
    """``folder/<sha256>/<name>``, written once (a temporary file, then ``os.replace``)."""
    path = folder / shipped.sha256 / shipped.name
    if path.is_file() and path.stat().st_size == shipped.size:
        return path
    if hashlib.sha256(data).hexdigest() != shipped.sha256:
        raise ClusterError(f"the Dask worker {_worker_name()} received {len(data)} bytes for {shipped.name} that "
                           f"are not the client's archive (SHA-256 {shipped.sha256[:12]}...)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".incoming-")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


#: per worker process: sha256 -> the checked, cached archive
_materialized: Dict[str, Path] = {}


def materialize(shipped: ShippedSSP) -> Path:
    """The archive ``shipped`` describes, as a checked file in this worker's cache.

    Written by the run's worker plugin when the worker took it; written here from the
    plugin's bytes if it is not there (yet). Checked once per worker process.

    Raises
    ------
    ClusterError
        This worker's stewart-cosim version differs, or it has neither the file nor the plugin.
    SSPError
        An FMU of the archive has no binary for this worker's platform.
    """
    known = _materialized.get(shipped.sha256)
    if known is not None and known.is_file():
        return known
    from distributed import get_worker

    from cosim import __version__

    worker = get_worker()
    if __version__ != shipped.version:
        raise ClusterError(f"the Dask worker {worker.address} runs stewart-cosim {__version__}, the client "
                           f"{shipped.version}; install the client's version on the workers")
    folder = Path(worker.local_directory) / CACHE_FOLDER
    path = folder / shipped.sha256 / shipped.name
    if not (path.is_file() and path.stat().st_size == shipped.size):
        plugin = worker.plugins.get(shipped.plugin)
        if plugin is None:
            raise ClusterError(f"the Dask worker {worker.address} has neither {shipped.name} (SHA-256 "
                               f"{shipped.sha256[:12]}...) in {folder} nor the plugin {shipped.plugin} that brings "
                               "it; see the worker's log")
        path = _write_cached(folder, shipped, plugin.data)
    check_platform(path, shipped.origin)
    _materialized[shipped.sha256] = path
    return path


def check_platform(archive: Path, label: str, platform: Optional[str] = None) -> None:
    """Refuse an archive with an FMU that has no binary for ``platform`` (default: this process's, fmpy's name).

    Raises
    ------
    SSPError
        Naming the FMU, the platform, the binaries it has, and what to do.
    """
    if platform is None:
        from fmpy import platform as fmpy_platform

        platform = fmpy_platform
    problems = []
    with zipfile.ZipFile(archive) as outer:
        for member in outer.namelist():
            if not member.endswith(".fmu"):
                continue
            with outer.open(member) as raw, zipfile.ZipFile(raw) as fmu:
                platforms = sorted({n.split("/")[1] for n in fmu.namelist()
                                    if n.startswith("binaries/") and n.count("/") >= 2 and not n.endswith("/")})
            if platform not in platforms:
                problems.append(f"{member} has binaries for {', '.join(platforms) or 'no platform'}")
    if problems:
        raise SSPError(f"the Dask worker {_worker_name()} ({platform}) cannot run these FMUs: "
                       + "; ".join(problems) + ". Run the workers on the platform the FMUs were built for, "
                       "or build them there (`stewart-cosim build`) and send that package", file=label)


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        import socket

        return socket.gethostname()


def _relocated(obj, origin: str, path: str):
    """``obj`` with its ``ssp`` field set to ``path`` if it is a dataclass naming ``origin``; else ``obj``."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type) and getattr(obj, "ssp", None) == origin:
        return dataclasses.replace(obj, ssp=path)
    return obj


def _run_point(fn, item, shipped: Optional[ShippedSSP]):
    """The task: find the shipped package, point ``fn`` and ``item`` at it, run ``fn(item)``."""
    if shipped is not None:
        local = str(materialize(shipped))
        fn, item = _relocated(fn, shipped.origin, local), _relocated(item, shipped.origin, local)
    return fn(item)


# --------------------------------------------------------------------------- running
def dask_map(fn: Callable, items: Sequence, cluster, ssp=None, progress: bool = False, desc: str = "",
             label: Optional[Callable[[Any], str]] = None) -> list:
    """``[fn(x) for x in items]`` on Dask, the package at ``ssp`` shipped to the workers.

    Parameters
    ----------
    fn : callable
        Picklable; run as ``fn(item)`` on a worker.
    items : sequence
        One task each.
    cluster
        See :func:`connect`.
    ssp : path, optional
        The package that ``fn`` or the items name in a dataclass field ``ssp`` (equal to
        ``str(ssp)``); shipped as the module docstring says. ``None``: nothing shipped,
        paths are used as they are.
    progress, desc
        A progress bar on stderr.
    label : callable, optional
        ``label(item)`` names a point in messages (default ``repr``).

    Raises
    ------
    ClusterError
        See :func:`connect`; also when points could not finish: every such point is named.
    Exception
        An error raised by ``fn`` itself (the first to arrive; the other points are cancelled), as a
        serial run raises it.
    """

    items = list(items)
    label = label or repr
    client, close = connect(cluster)
    address = getattr(client.scheduler, "address", None) or str(cluster)
    try:
        _wait_for_workers(client, address)
        shipped, unregister = ship(client, ssp) if ssp is not None else (None, lambda: None)
        try:
            return _gather(client, address, fn, items, shipped, progress_bar(len(items), progress, desc), label)
        finally:
            unregister()
    finally:
        close()


def _gather(client, address: str, fn, items: list, shipped: Optional[ShippedSSP], bar, label) -> list:
    from dask.distributed import wait

    run = uuid.uuid4().hex[:12]
    futures = [client.submit(_run_point, fn, x, shipped, key=f"{TASK_PREFIX}-{run}-{i}")
               for i, x in enumerate(items)]
    index = {f.key: i for i, f in enumerate(futures)}
    out: List[Any] = [None] * len(items)
    errors: Dict[int, BaseException] = {}
    lost: Dict[int, str] = {}
    pending = set(futures)
    idle_since = None
    while pending and not errors:
        try:
            wait(list(pending), timeout=2.0, return_when="FIRST_COMPLETED")
        except Exception:  # a timeout, or futures cancelled: their states say which
            pass
        done = {f for f in pending if f.done()}
        pending -= done
        for f in done:
            i = index[f.key]
            if f.status == "finished":
                out[i] = f.result()
            elif f.status == "error" and not _is_cluster_failure(f.exception()):
                errors[i] = f.exception()
            elif f.status == "error":  # KilledWorker: its workers died while running it
                lost[i] = f"their workers died while running them ({type(f.exception()).__name__})"
            elif client.status != "running":
                lost[i] = "the connection to the scheduler was lost (it stopped, or the network failed)"
            else:
                lost[i] = "the scheduler cancelled them"
            bar.update(1)
        if pending and not done:
            idle_since = _check_workers(client, address, idle_since, [label(items[index[f.key]]) for f in pending])
    bar.close()
    if errors:
        for f in futures:
            f.cancel()
        raise errors[min(errors)]
    if lost:
        names = [label(items[i]) for i in sorted(lost)]
        reasons = "; ".join(sorted(set(lost.values())))
        raise ClusterError(f"{len(lost)} of {len(items)} points did not finish on the Dask cluster at {address}: "
                           + "; ".join(names) + f": {reasons[:300]}. Dask runs a point again when its worker "
                           "dies, up to distributed.scheduler.allowed-failures times; check the scheduler's and "
                           "the workers' logs, and run again", address=address, failed=names)
    return out


def _is_cluster_failure(e: BaseException) -> bool:
    from distributed.scheduler import KilledWorker

    try:
        from distributed.comm.core import CommClosedError
    except ImportError:  # pragma: no cover - older distributed
        CommClosedError = OSError
    return isinstance(e, (KilledWorker, CommClosedError))


def _n_workers(client) -> int:
    return len(client.scheduler_info().get("workers", {}))


def _wait_for_workers(client, address: str) -> None:
    if _n_workers(client):
        return
    try:
        client.wait_for_workers(1, timeout=NO_WORKERS_TIMEOUT)
    except TimeoutError:
        raise ClusterError(f"the Dask scheduler at {address} has no workers (waited {NO_WORKERS_TIMEOUT:g} s); "
                           f"start them with `dask worker {address} --nthreads 1` in an environment with "
                           "stewart-cosim installed", address=address) from None


def _check_workers(client, address: str, idle_since: Optional[float], waiting: List[str]) -> Optional[float]:
    """Raise when the cluster has had no workers for :data:`NO_WORKERS_TIMEOUT` while points wait."""
    try:
        n = _n_workers(client)
    except Exception:  # the scheduler is reconnecting; the futures' state will say
        return idle_since
    if n:
        return None
    now = time.monotonic()
    if idle_since is None:
        return now
    if now - idle_since > NO_WORKERS_TIMEOUT:
        raise ClusterError(f"the Dask cluster at {address} has had no workers for {NO_WORKERS_TIMEOUT:g} s; "
                           f"{len(waiting)} points did not run: " + "; ".join(waiting) + ". Start workers with "
                           f"`dask worker {address} --nthreads 1` and run again", address=address, failed=waiting)
    return idle_since
