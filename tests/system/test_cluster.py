"""Running on a Dask cluster of real processes: ``dask scheduler`` and two ``dask worker`` started here.

The workers run in a folder of their own, so a path that the client's command names
(the default relative ``stewart-build/StewartIsolation.ssp``) does not exist for them: the
package reaches them as bytes (:mod:`cosim.analysis.cluster`). Each run is compared with a
run in one process, number for number. A worker killed while it runs a point costs
nothing but time. A scheduler that is not there is one short message.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import zipfile
from pathlib import Path
from typing import Dict, List, Optional

import pytest

from cosim.analysis.frequency import stepped_sine
from cosim.analysis.cluster import TASK_PREFIX, check_platform
from cosim.errors import SSPError

pytestmark = pytest.mark.fmu

BIN = Path(sys.executable).parent
IN, OUT = "excitation.base.pose[1]", "plant.payload.pose[1]"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env() -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = "1"
    return env


class DaskCluster:
    """A scheduler and ``n`` workers (``--nthreads 1``, no nanny), each a process of its own, in ``root``."""

    def __init__(self, root: Path, n: int = 2, scheduler_env: Optional[Dict[str, str]] = None):
        self.root = root
        self.scheduler_env = scheduler_env or {}
        root.mkdir(parents=True, exist_ok=True)
        self.procs: List[subprocess.Popen] = []
        self.logs: List[Path] = []
        self.address = f"tcp://127.0.0.1:{_free_port()}"
        self.worker_dirs: List[Path] = []
        self.client = None
        try:
            self._start(n)
        except BaseException:
            self.close()
            raise

    def _spawn(self, name: str, argv: List[str], cwd: Path, env: Optional[Dict[str, str]] = None):
        log = self.root / f"{name}.log"
        self.logs.append(log)
        with open(log, "w") as fh:
            proc = subprocess.Popen([str(BIN / "dask"), *argv], cwd=cwd, stdout=fh, stderr=subprocess.STDOUT,
                                    env=_env() | (env or {}))
        self.procs.append(proc)
        return proc

    def _start(self, n: int) -> None:
        from distributed import Client

        port = self.address.rsplit(":", 1)[1]
        self._spawn("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard",
                                        "--dashboard-address", "127.0.0.1:0"], self.root, self.scheduler_env)
        cwd = self.root / "workers"  # not the client's folder: stewart-build/... does not exist here
        cwd.mkdir()
        for i in range(n):
            local = cwd / f"w{i}"
            self.worker_dirs.append(local)
            self._spawn(f"worker{i}", ["worker", self.address, "--nthreads", "1", "--no-nanny", "--host",
                                       "127.0.0.1", "--worker-port", str(_free_port()), "--no-dashboard",
                                       "--local-directory", str(local), "--name", f"w{i}"], cwd)
        self.client = Client(self.address, timeout=60)
        if n:
            self.client.wait_for_workers(n, timeout=120)

    @property
    def workers(self) -> List[subprocess.Popen]:
        return self.procs[1:]

    def cached(self, i: int) -> List[Path]:
        """The archives in worker ``i``'s cache."""
        return sorted(self.worker_dirs[i].rglob("stewart-cosim-ssp/*/*.ssp"))

    def log_tail(self) -> str:
        return "\n".join(f"--- {p.name}\n" + "\n".join(p.read_text(errors="replace").splitlines()[-15:])
                         for p in self.logs if p.exists())

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        # the workers first, then the scheduler: a worker whose scheduler is gone waits for it while it closes
        for group in (self.procs[1:], self.procs[:1]):
            for p in group:
                if p.poll() is None:
                    p.terminate()
            for p in group:
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = DaskCluster(tmp_path_factory.mktemp("dask"))
    yield c
    c.close()


@pytest.fixture
def own_cluster(tmp_path):
    """``own_cluster(n=2, scheduler_env=None)``: a cluster for one test (which may kill its workers)."""
    made: List[DaskCluster] = []

    def make(n: int = 2, scheduler_env: Optional[Dict[str, str]] = None) -> DaskCluster:
        made.append(DaskCluster(tmp_path / f"dask{len(made)}", n, scheduler_env))
        return made[-1]

    yield make
    for c in made:
        c.close()


@pytest.fixture
def client_dir(tmp_path, default_system):
    """The folder the command runs in, with the session's build as its ``stewart-build/`` (FMUs up to date)."""
    d = tmp_path / "client"
    d.mkdir()
    shutil.copytree(default_system.build_dir, d / "stewart-build")
    return d


def _cli(cwd: Path, *argv, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "stewart-cosim"), *map(str, argv)], cwd=cwd, capture_output=True, text=True,
                          env=_env(), timeout=timeout)


def _frf(cwd: Path, json_name: str, *extra) -> subprocess.CompletedProcess:
    return _cli(cwd, "frf", *extra, "--in", IN, "--out", OUT, "--json", json_name)


def _points(path: Path) -> List[tuple]:
    """What a run computed, per point (no wall times)."""
    d = json.loads(path.read_text())
    return [(p["w"], tuple(p["H"]), p["steps"], p["input_amplitude"], p["output_amplitude"], p["converged"])
            for p in d["points"]]


def _clean(stderr: str) -> None:
    """Nothing of Dask's on the console: no log lines, no traceback."""
    noise = [line for line in stderr.splitlines() if "INFO" in line or "distributed." in line
             or "Traceback" in line]
    assert not noise, stderr


def test_default_relative_path_runs_on_workers_elsewhere_and_equals_a_local_run(cluster, client_dir):
    """``frf`` with no SSP (``stewart-build/StewartIsolation.ssp``, relative to the client's folder) on the scheduler."""
    w = "1,10,60.6,300,1000"
    remote = _frf(client_dir, "remote.json", "--w", w, "--scheduler", cluster.address)
    assert remote.returncode == 0, remote.stderr + cluster.log_tail()
    _clean(remote.stderr)
    assert not (cluster.root / "workers" / "stewart-build").exists()
    local = _frf(client_dir, "local.json", "--w", w, "--serial")
    assert local.returncode == 0, local.stderr
    assert _points(client_dir / "remote.json") == _points(client_dir / "local.json")
    assert remote.stdout.replace("remote.json", "") == local.stdout.replace("local.json", "")
    # every worker that ran a point holds one archive, the client's bytes, under its hash
    sha = hashlib.sha256((client_dir / "stewart-build" / "StewartIsolation.ssp").read_bytes()).hexdigest()
    cached = cluster.cached(0) + cluster.cached(1)
    assert cached and all(p.parent.name == sha and p.name == "StewartIsolation.ssp" for p in cached), cached
    assert all(hashlib.sha256(p.read_bytes()).hexdigest() == sha for p in cached)


def test_a_variant_folder_with_native_and_python_fmus_is_packed_and_shipped(cluster, client_dir):
    """A variant ``.ssd`` in a folder that holds its FMUs (the Python plant with our FMI binary, the native
    controller): packed on the client, cached on the workers under the packed archive's hash, and equal to
    the local run. (The address without ``tcp://``, as a user may type it.)"""
    from stewart_cosim.system import SSP_SOURCE, runnable_ssp

    packed = runnable_ssp(SSP_SOURCE / "native_controller.ssd", client_dir / "stewart-build")  # builds LADRCNative
    variant = client_dir / "variant"
    with zipfile.ZipFile(packed.path) as z:
        z.extractall(variant)
        assert {"resources/StewartPlatform.fmu", "resources/LADRCNative.fmu"} <= set(z.namelist())
    (variant / "SystemStructure.ssd").rename(variant / "native_controller.ssd")
    ssd = "variant/native_controller.ssd"  # relative, and not an archive: the workers cannot open it
    address = cluster.address.replace("tcp://", "")  # host:port means tcp
    remote = _frf(client_dir, "remote.json", ssd, "--w", "60.6,300", "--scheduler", address)
    assert remote.returncode == 0, remote.stderr + cluster.log_tail()
    _clean(remote.stderr)
    local = _frf(client_dir, "local.json", ssd, "--w", "60.6,300", "--serial")
    assert local.returncode == 0, local.stderr
    assert _points(client_dir / "remote.json") == _points(client_dir / "local.json")
    cached = [p for p in cluster.cached(0) + cluster.cached(1) if p.name == "variant_native_controller.ssp"]
    assert cached, cluster.cached(0) + cluster.cached(1)
    with zipfile.ZipFile(cached[0]) as z:  # the plant carries our FMI binary (its sources ship with it)
        with z.open("resources/StewartPlatform.fmu") as raw, zipfile.ZipFile(raw) as plant:
            assert {"binaries/linux64/StewartPlatform.so", "sources/pyfmu_fmi2.c"} <= set(plant.namelist())


def _run_and_kill_a_worker(cluster: DaskCluster, client_dir: Path, w: List[float]) -> subprocess.CompletedProcess:
    """``frf`` at ``w`` on ``cluster``; SIGKILL the first worker that starts a point, while it runs it."""
    run = subprocess.Popen([str(BIN / "stewart-cosim"), "frf", "--in", IN, "--out", OUT, "--json", "remote.json",
                            "--w", ",".join(map(str, w)), "--scheduler", cluster.address],
                           cwd=client_dir, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    try:
        names = {a: int(info["name"][1:]) for a, info in cluster.client.scheduler_info()["workers"].items()}
        victim = None
        deadline = time.monotonic() + 120
        while victim is None and time.monotonic() < deadline and run.poll() is None:
            busy = cluster.client.run(lambda dask_worker: [str(t.key) for t in dask_worker.state.executing])
            victim = next((names[a] for a, keys in sorted(busy.items()) if keys), None)
            time.sleep(0.05)
        assert victim is not None, "no worker started a point\n" + cluster.log_tail()
        time.sleep(0.3)  # inside the point (each takes more than a second)
        assert run.poll() is None
        cluster.workers[victim].send_signal(signal.SIGKILL)
        cluster.workers[victim].wait(timeout=10)
        run.communicate(timeout=300)
    finally:
        if run.poll() is None:
            run.kill()
    out, err = run.communicate()
    return subprocess.CompletedProcess(run.args, run.returncode, out, err)


def _with_foreign_python(archive: Path, out: Path) -> Path:
    """``archive`` with every Python FMU's ``resources/pyfmu.cfg`` naming a Python that does not exist here."""
    def retarget(fmu: bytes) -> bytes:
        import io

        src, buf = zipfile.ZipFile(io.BytesIO(fmu)), io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as dst:
            for info in src.infolist():
                data = src.read(info)
                if info.filename == "resources/pyfmu.cfg":
                    data = re.sub(rb"(?m)^python\.executable = .*$", b"python.executable = /opt/elsewhere/bin/python3.9",
                                  data)
                    data = re.sub(rb"(?m)^python\.libpython = .*$", b"python.libpython = /opt/elsewhere/lib/"
                                  b"libpython3.9.so.1.0", data)
                    data = re.sub(rb"(?m)^python\.version = .*$", b"python.version = 3.9", data)
                    assert b"/opt/elsewhere" in data
                dst.writestr(info, data)
        return buf.getvalue()

    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename.endswith(".fmu") and b"resources/pyfmu.cfg" in data:
                data = retarget(data)
            dst.writestr(info, data)
    return out


def test_the_python_recorded_in_the_fmus_is_not_needed_on_a_worker(cluster, client_dir):
    """The Python FMUs record the Python that built them (``resources/pyfmu.cfg``) for hosts without Python; a
    worker runs them in its own interpreter, so FMUs that name a Python absent from the worker give the same
    numbers. (What must match on a worker is its platform and stewart-cosim; see cosim/cluster.py.)"""
    foreign = _with_foreign_python(client_dir / "stewart-build" / "StewartIsolation.ssp", client_dir / "foreign.ssp")
    remote = _frf(client_dir, "remote.json", "foreign.ssp", "--w", "60.6", "--scheduler", cluster.address)
    assert remote.returncode == 0, remote.stderr + cluster.log_tail()
    local = _frf(client_dir, "local.json", "--w", "60.6", "--serial")
    assert local.returncode == 0, local.stderr
    assert _points(client_dir / "remote.json") == _points(client_dir / "local.json")
    sha = hashlib.sha256(foreign.read_bytes()).hexdigest()
    assert any(p.parent.name == sha for p in cluster.cached(0) + cluster.cached(1))


def test_a_worker_killed_mid_run_costs_nothing_but_time(own_cluster, client_dir, default_system):
    """SIGKILL a worker while it runs a point: Dask runs that point again on the other worker; the command
    succeeds with the numbers of a run in one process."""
    cluster = own_cluster()
    w = [1.0, 1.25, 1.6]
    done = _run_and_kill_a_worker(cluster, client_dir, w)
    assert done.returncode == 0, done.stderr + cluster.log_tail()
    _clean(done.stderr)
    reference = stepped_sine(default_system.ssp, IN, OUT, w)
    got = json.loads((client_dir / "remote.json").read_text())["points"]
    assert [complex(*p["H"]) for p in got] == list(reference.H)
    assert [p["steps"] for p in got] == [p.steps for p in reference.points]
    assert "Remove worker" in cluster.logs[0].read_text()


def test_points_lost_with_their_worker_are_named(own_cluster, client_dir):
    """A scheduler that gives up on a point at its worker's first death (allowed-failures 0): the command
    finishes the others and names exactly the points the killed worker held, with exit code 10."""
    cluster = own_cluster(scheduler_env={"DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"})
    w = [1.0, 1.25, 1.6]
    done = _run_and_kill_a_worker(cluster, client_dir, w)
    assert done.returncode == 10, done.stderr + cluster.log_tail()
    assert "Traceback" not in done.stderr
    error = done.stderr[done.stderr.index("error:"):]
    assert len(error.strip().splitlines()) <= 3, error
    # the scheduler's own record of the points it gave up on (those the killed worker held)
    failed = re.findall(rf"Task {TASK_PREFIX}-\w+-(\d+) marked as failed", cluster.logs[0].read_text())
    lost = sorted({w[int(i)] for i in failed})
    assert lost, cluster.log_tail()
    assert f"{len(lost)} of {len(w)} points did not finish on the Dask cluster at {cluster.address}" in error
    named = [x for x in w if f"w = {x:g} rad/s" in error]
    assert named == lost, (named, lost, error)
    assert not (client_dir / "remote.json").exists()


@pytest.mark.slow
def test_a_scheduler_that_dies_mid_run_is_one_message(own_cluster, client_dir):
    """SIGKILL the scheduler while points run: after Dask's reconnection timeout, exit code 10 naming every
    unfinished point and the lost connection."""
    cluster = own_cluster()
    run = subprocess.Popen([str(BIN / "stewart-cosim"), "frf", "--in", IN, "--out", OUT, "--w", "0.5,0.6",
                            "--scheduler", cluster.address], cwd=client_dir, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, env=_env())
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and run.poll() is None:
            busy = cluster.client.run(lambda dask_worker: [str(t.key) for t in dask_worker.state.executing])
            if any(busy.values()):
                break
            time.sleep(0.05)
        cluster.client.close()
        cluster.client = None
        cluster.procs[0].send_signal(signal.SIGKILL)
        out, err = run.communicate(timeout=300)
    finally:
        if run.poll() is None:
            run.kill()
            run.communicate()
    assert run.returncode == 10, err
    assert "Traceback" not in err
    assert (f"2 of 2 points did not finish on the Dask cluster at {cluster.address}: w = 0.5 rad/s; w = 0.6 rad/s: "
            "the connection to the scheduler was lost") in err, err


def test_a_scheduler_without_workers_is_reported(own_cluster, monkeypatch, default_system):
    import cosim.analysis.cluster
    from cosim.analysis.cluster import ClusterError

    cluster = own_cluster(n=0)
    monkeypatch.setattr(cosim.analysis.cluster, "NO_WORKERS_TIMEOUT", 1.0)
    t0 = time.monotonic()
    with pytest.raises(ClusterError) as e:
        stepped_sine(default_system.ssp, IN, OUT, [60.0], cluster=cluster.address)
    assert time.monotonic() - t0 < 15
    assert f"the Dask scheduler at {cluster.address} has no workers" in str(e.value)
    assert f"dask worker {cluster.address}" in str(e.value)


@pytest.mark.slow
def test_a_cluster_that_loses_all_its_workers_is_reported(own_cluster, monkeypatch, default_system):
    """The only worker dies while it runs a point: the points wait for a worker; after NO_WORKERS_TIMEOUT the
    run stops, naming them."""
    import threading

    import cosim.analysis.cluster
    from cosim.analysis.cluster import ClusterError

    cluster = own_cluster(n=1)
    monkeypatch.setattr(cosim.analysis.cluster, "NO_WORKERS_TIMEOUT", 2.0)

    def kill_when_busy():
        while not any(cluster.client.run(lambda dask_worker: [str(t.key) for t in dask_worker.state.executing])
                      .values()):
            time.sleep(0.05)
        cluster.workers[0].send_signal(signal.SIGKILL)

    killer = threading.Thread(target=kill_when_busy, daemon=True)
    killer.start()
    with pytest.raises(ClusterError) as e:
        stepped_sine(default_system.ssp, IN, OUT, [0.5, 0.6], cluster=cluster.address)
    killer.join(timeout=5)
    assert f"the Dask cluster at {cluster.address} has had no workers for 2 s; 2 points did not run: " \
           "w = 0.5 rad/s; w = 0.6 rad/s" in str(e.value)


def test_an_unreachable_scheduler_is_one_paragraph_naming_the_address(client_dir):
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    t0 = time.monotonic()
    done = _cli(client_dir, "frf", "--in", IN, "--out", OUT, "--w", "60", "--scheduler", address, timeout=120)
    elapsed = time.monotonic() - t0
    assert done.returncode == 10, done.stderr
    assert elapsed < 40, elapsed  # the connection timeout (10 s), the start-up and the packing
    assert "Traceback" not in done.stderr
    error = done.stderr[done.stderr.index("error:"):]
    assert len(error.strip().splitlines()) <= 3, error
    assert f"cannot reach the Dask scheduler at {address}" in error
    assert "dask scheduler" in error and "--serial" in error


def test_an_fmu_without_a_binary_for_the_workers_platform_is_named(default_system):
    """The check a worker makes before running: the FMUs carry binaries of the platform they were built on."""
    check_platform(default_system.ssp, "StewartIsolation.ssp")  # this machine's: no complaint
    with pytest.raises(SSPError) as e:
        check_platform(default_system.ssp, "StewartIsolation.ssp", platform="darwin64")
    text = str(e.value)
    assert "(darwin64) cannot run these FMUs" in text
    assert "resources/StewartPlatform.fmu has binaries for linux64" in text
    assert "StewartIsolation.ssp" in text


@pytest.mark.slow
def test_reproduce_on_a_scheduler_equals_a_local_run(cluster, client_dir):
    """``reproduce --points 5`` with the default relative SSP on the scheduler and in one process: results.json
    equal, timings and provenance aside."""
    remote = _cli(client_dir, "reproduce", "--points", "5", "--out", "remote", "--scheduler", cluster.address,
                  timeout=1200)
    assert remote.returncode == 0, remote.stderr + cluster.log_tail()
    _clean(remote.stderr)
    local = _cli(client_dir, "reproduce", "--points", "5", "--out", "local", "--serial", timeout=1200)
    assert local.returncode == 0, local.stderr

    def numbers(folder):
        d = json.loads((client_dir / folder / "results.json").read_text())
        d.pop("provenance")
        d.pop("timing_s", None)
        return _strip_times(d)

    assert numbers("remote") == numbers("local")


def _strip_times(x):
    if isinstance(x, dict):
        return {k: _strip_times(v) for k, v in x.items() if k not in ("wall_time", "wall_time_s", "cpu_time_s")}
    if isinstance(x, list):
        return [_strip_times(v) for v in x]
    return x


def test_a_busy_dashboard_port_is_no_warning(caplog):
    """With another Dask cluster on port 8787, every LocalCluster warned "Port 8787 is already in use"
    (frf and regress start one per curve: four times); the dashboard takes a free port, said once."""
    import logging
    import socket
    import warnings

    from cosim.analysis import cluster

    holder = socket.socket()
    try:
        holder.bind(("127.0.0.1", 8787))
        holder.listen()
    except OSError:
        pass  # taken already: by another cluster, as in the report
    said_before = cluster._DASHBOARD_SAID
    cluster._DASHBOARD_SAID = False
    try:
        with warnings.catch_warnings(record=True) as caught, caplog.at_level(logging.INFO, "cosim"):
            warnings.simplefilter("always")
            for _ in range(2):
                client, close = cluster.connect(1)
                close()
    finally:
        holder.close()
        cluster._DASHBOARD_SAID = said_before
    assert not [w for w in caught if "already in use" in str(w.message)]
    said = [r.getMessage() for r in caplog.records
            if r.name == "cosim.analysis.cluster" and "dashboard" in r.getMessage()]
    assert len(said) == 1 and "http://" in said[0]
