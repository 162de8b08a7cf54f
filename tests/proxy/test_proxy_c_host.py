"""The proxy is an FMI 2.0 binary: a plain C host (``tests/hosts/fmi2_host.c``) with an empty environment uses it.

No Python in the host, no SIGPIPE handling, no logger proxy: the crash is still a
status the host can act on, with the message in its log.
"""
from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path

import pytest

from crashkit import CRASH_SOURCE, MODES

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    from cosim.fmi.compile import compile_executable, fmi_headers

    return compile_executable([REPO / "tests" / "hosts" / "fmi2_host.c"], tmp_path_factory.mktemp("host"),
                              "fmi2_host", [fmi_headers("2")], ["dl", "m"])


@pytest.fixture(scope="module")
def proxied_crash(crash_fmu, tmp_path_factory) -> Path:
    from cosim.fmi.proxy import prepare_out_of_process

    work = tmp_path_factory.mktemp("c_host_fmu")
    with zipfile.ZipFile(crash_fmu) as z:
        z.extractall(work / "unzipped")
    return prepare_out_of_process("vendor", work / "unzipped", "CrashTest", work / "proxied", timeout=5.0)


def guid() -> str:
    return re.search(r'#define CRASH_GUID "([^"]+)"', CRASH_SOURCE.read_text()).group(1)


def run(c_host, fmu_dir, *options, steps=100):
    return subprocess.run([str(c_host), "time", *options, "--name", "vendor", str(fmu_dir), "CrashTest", guid(),
                           "0.001", str(steps)], capture_output=True, text=True, timeout=60, env={})


def test_a_c_host_steps_a_healthy_proxied_fmu(c_host, proxied_crash):
    proc = run(c_host, proxied_crash, "--in", "0", "--out", "1", steps=2000)
    assert proc.returncode == 0, proc.stderr
    values = dict(line.split("=", 1) for line in proc.stdout.split() if "=" in line)
    assert int(values["n_steps"]) == 2000 and float(values["us_per_doStep"]) > 0


@pytest.mark.parametrize("mode, ended", [("segfault", "died of signal 11"), ("exit", "exited with code 3")],
                         ids=["segfault", "exit"])
def test_a_c_host_gets_fmi2fatal_and_the_reason(c_host, proxied_crash, mode, ended):
    proc = run(c_host, proxied_crash, "--set", "2=0.05", "--set-integer", f"3={MODES[mode]}")
    assert proc.returncode == 1, (proc.returncode, proc.stderr)  # the host's "a call failed", not a crash
    assert ended in proc.stderr and "fmi2DoStep(currentCommunicationPoint = 0.05" in proc.stderr, proc.stderr
