"""The default system's results do not depend on the BLAS kernel the process picks, and
the libm code glibc picks changes them by rounding at most.

OpenBLAS chooses a kernel per CPU at load time, and ``OPENBLAS_CORETYPE`` overrides
the choice; kernels sum the terms of a product in different orders, so anything that
goes through BLAS can differ in its last bits between two machines, or between two
shells on one machine. The FMUs' set-up (equilibrium, linearization, matrix
exponential, decoupling matrix) and stepping run in their compiled cores with a fixed
order of operations and call no BLAS, so a run is the same doubles under every kernel.

Each run is a fresh process (OpenBLAS reads the variable once, when it loads), 0.2 s
of the default system through :func:`cosim.simulate_ssp`, every output recorded; the
runs under the other kernels must equal the one under the default kernel bit for bit.

The C cores call libm (sin, cos, exp, ...), and glibc picks among implementations of
those by CPU: with FMA (every x86-64 CPU since about 2013) other code than without, and
the two differ in the last bit for some arguments (measured on this project's machines:
5 to 200 of 10^6 arguments of cos, sin and exp). So across CPUs the claim is narrower:
a run where libm takes the code without FMA (``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA``)
agrees with the default one to 1e-12 of each output group's largest magnitude.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytestmark = pytest.mark.fmu

SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    import threadpoolctl
    import cosim

    start_values = json.loads(sys.argv[3])
    result = cosim.simulate_ssp(sys.argv[1], stop_time=0.2, start_values=start_values)
    np.save(sys.argv[2], result)
    print(json.dumps(sorted(i.get("architecture") or "?" for i in threadpoolctl.threadpool_info()
                            if i.get("internal_api") == "openblas")))
""")

CASES = {"linear": {}, "nonlinear": {"plant.solver.mode": "nonlinear"}}


@pytest.mark.parametrize("case", list(CASES))
def test_a_run_is_the_same_doubles_under_every_blas_kernel(case, default_system, blas_kernels, tmp_path):
    script = tmp_path / "run.py"
    script.write_text(SCRIPT)
    results = []
    for i, (label, _, env) in enumerate(blas_kernels):
        out = tmp_path / f"run{i}.npy"
        proc = subprocess.run([sys.executable, str(script), str(default_system.ssp), str(out),
                               json.dumps(CASES[case])], env=env,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"the run under kernel {label} failed:\n{proc.stdout}\n{proc.stderr}"
        results.append((label, json.loads(proc.stdout.strip().splitlines()[-1]), np.load(out)))
    (label0, kernel0, first), rest = results[0], results[1:]
    assert first.size > 0 and len(first) == 401
    for label, kernel, result in rest:
        assert kernel != kernel0, f"the run under {label} picked the default kernel {kernel0}: not a comparison"
        assert result.dtype == first.dtype
        differ = [name for name in first.dtype.names if not np.array_equal(result[name], first[name])]
        assert not differ, (f"{case} mode: {len(differ)} of {len(first.dtype.names)} outputs differ between "
                            f"kernels {label0} and {label}, e.g. {differ[:5]}; largest difference "
                            f"{max(np.abs(result[n] - first[n]).max() for n in differ):.3g}")


#: glibc's libm without its FMA (and AVX2) code
NO_FMA = "glibc.cpu.hwcaps=-AVX2,-FMA"
#: a fingerprint of the libm code a process runs: cos, sin and exp over 10^6 arguments
LIBM_PROBE = textwrap.dedent("""
    import hashlib, math, struct
    x, h = 1e-6, hashlib.sha256()
    for _ in range(1000000):
        h.update(struct.pack("<3d", math.cos(x), math.sin(3 * x), math.exp(x)))
        x *= 1.0000117
        if x > 0.5:
            x = 1e-6
    print(h.hexdigest())
""")
#: agreement of a run under the other libm code, relative to each output group's largest magnitude
LIBM_RTOL = 1e-12


def _groups(names):
    """``{group: [outputs]}``: outputs grouped by their name before the index (``plant.payload.pose``)."""
    out = {}
    for n in names:
        if n != "time":
            out.setdefault(n.split("[")[0], []).append(n)
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's tunables")
@pytest.mark.parametrize("case", list(CASES))
def test_a_run_under_libms_code_without_fma_agrees_to_rounding(case, default_system, tmp_path):
    base = {k: v for k, v in os.environ.items() if k != "GLIBC_TUNABLES"}
    envs = {"default libm": base, "libm without FMA": {**base, "GLIBC_TUNABLES": NO_FMA}}
    probes = {label: subprocess.run([sys.executable, "-c", LIBM_PROBE], env=env, capture_output=True, text=True,
                                    timeout=120).stdout.strip() for label, env in envs.items()}
    assert all(probes.values()), probes
    if len(set(probes.values())) == 1:
        pytest.skip(f"glibc runs the same libm code with and without {NO_FMA} here (a CPU without FMA, "
                    "or not glibc): nothing to compare")
    script = tmp_path / "run.py"
    script.write_text(SCRIPT)
    runs = {}
    for i, (label, env) in enumerate(envs.items()):
        out = tmp_path / f"run{i}.npy"
        proc = subprocess.run([sys.executable, str(script), str(default_system.ssp), str(out),
                               json.dumps(CASES[case])], env=env, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"the run with {label} failed:\n{proc.stdout}\n{proc.stderr}"
        runs[label] = np.load(out)
    a, b = runs.values()
    worst = {}
    for group, names in _groups(a.dtype.names).items():
        scale = max(np.abs(a[n]).max() for n in names)
        diff = max(np.abs(a[n] - b[n]).max() for n in names)
        worst[group] = diff / scale if scale > 0 else (0.0 if diff == 0 else np.inf)
    print(f"\n{case} mode, libm without FMA: largest relative difference {max(worst.values()):.3g}")
    assert max(worst.values()) <= LIBM_RTOL, worst
