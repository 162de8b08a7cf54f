"""Our FMUs in a plain C host with an empty environment: they load, give fmpy's numbers, never abort.

The host is ``tests/hosts/fmi2_host.c`` (compiled by ``conftest.py``), run as a
child process with ``env={}``: no ``PATH``, no ``PYTHONHOME``, no ``PYTHONPATH``, no
interpreter in the process unless the FMU brings one. Three properties:

- **loads anywhere**: each FMU runs the host's ``replay`` mode (instantiate,
  initialize, step, terminate, free) and the process exits with status 0;
- **same numbers**: each FMU, given the inputs it had in a closed-loop run of the
  default system (``ladrc_500_500``, 1 s at 2 kHz, our master) and the parameters
  the master set, gives the same outputs in the C host as under fmpy's
  ``FMU2Slave`` with the same calling sequence, bit for bit (same FMU, same inputs,
  same arithmetic: exact equality is the requirement);
- **no abort, ever**: the three FMUs together, closed loop, 100 cycles of
  instantiate / initialize / 20000 steps / terminate / free in one process, exit
  status 0 (and every cycle ends on the same values).
"""
from __future__ import annotations

import re
from fractions import Fraction

import numpy as np
import pytest

from anyhost_testkit import (COMPONENTS, STEP, first_differences, parameter_args, read_output_csv, step_time,
                             write_input_csv)

pytestmark = pytest.mark.fmu

ALL = pytest.mark.parametrize("component", list(COMPONENTS), ids=list(COMPONENTS.values()))

#: steps of the smoke test
SMOKE_STEPS = 200
#: the no-abort run: cycles and steps per cycle (10 s of simulated time each)
CYCLES, CYCLE_STEPS = 100, 20000
#: how first_differences names the two sides when fmpy's replay is compared with the master
LOOP_LABELS = ("fmpy replay", "master")


def _vr_list(fmu, names):
    return ",".join(str(fmu.vr(n)) for n in names)


def _replay(run_host, fmu, tmp_path, n_steps, input_names=(), inputs=None, parameters=(), extra_env=None):
    """Run the host's replay mode; return (HostRun, header, rows)."""
    values = np.zeros((n_steps, 0)) if inputs is None else inputs
    in_csv = write_input_csv(tmp_path / f"{fmu.model_identifier}_in.csv", fmu, input_names, values)
    out_csv = tmp_path / f"{fmu.model_identifier}_out.csv"
    run = run_host("replay", *parameter_args(parameters), *fmu.replay_args, repr(STEP), n_steps, in_csv, out_csv,
                   _vr_list(fmu, fmu.outputs), extra_env=extra_env)
    if not out_csv.exists():
        return run, None, None
    header, rows = read_output_csv(out_csv)
    return run, header, rows


@ALL
def test_replay_runs_in_an_empty_environment(component, host_fmus, run_host, tmp_path):
    """Start values, no inputs set: the FMU steps in a bare process and the process exits with 0."""
    fmu = host_fmus[component]
    run, header, rows = _replay(run_host, fmu, tmp_path, SMOKE_STEPS)
    assert run.returncode == 0, f"{fmu.model_identifier} in the C host:" + run.describe()
    assert header == ["time"] + [str(fmu.vr(n)) for n in fmu.outputs], run.describe()
    assert rows.shape == (SMOKE_STEPS, 1 + len(fmu.outputs)), run.describe()
    assert np.array_equal(rows[:, 0], [step_time(k + 1) for k in range(SMOKE_STEPS)]), run.describe()
    assert np.isfinite(rows).all(), run.describe()


@ALL
def test_replay_gives_fmpys_numbers_bit_for_bit(component, host_fmus, system_parameters, fmpy_reference,
                                                 closed_loop, run_host, tmp_path):
    """The closed loop's inputs of this FMU replayed in the C host and under fmpy: identical doubles."""
    fmu = host_fmus[component]
    names, inputs, expected = fmpy_reference(component)
    n = closed_loop.n_steps
    assert np.abs(expected).max() > 0, f"{component}: the reference is all zeros; the comparison would be empty"
    run, header, rows = _replay(run_host, fmu, tmp_path, n, names, inputs, system_parameters[component])
    context = f"{fmu.model_identifier} in the C host, inputs {names or 'none'}:" + run.describe()
    assert rows is not None and rows.shape == (n, 1 + len(fmu.outputs)), "no complete output file" + context
    assert np.array_equal(rows[:, 0], [step_time(k + 1) for k in range(n)]), context
    got = rows[:, 1:]
    assert np.array_equal(got, expected), first_differences(got, expected, fmu.outputs) + context
    assert run.returncode == 0, "same numbers, but the process did not end cleanly:" + context


@pytest.mark.parametrize("component", ["plant", "controller"], ids=[COMPONENTS["plant"], COMPONENTS["controller"]])
def test_replay_is_the_same_whichever_blas_kernel_the_host_picks(component, host_fmus, system_parameters,
                                                                   fmpy_reference, closed_loop, run_host,
                                                                   blas_kernels, tmp_path):
    """The same replay with ``OPENBLAS_CORETYPE`` set in the host's environment: fmpy's doubles still.

    The reference is computed in this process, under whatever kernel it picked; each
    host run forces another one (``blas_kernels`` checks that a child really picks
    it). The FMUs' stepping and set-up run in their compiled cores and call no BLAS,
    so the kernel must not show in a single bit.
    """
    fmu = host_fmus[component]
    names, inputs, expected = fmpy_reference(component)
    n = closed_loop.n_steps
    for label, overlay, _ in blas_kernels[1:]:
        run, _, rows = _replay(run_host, fmu, tmp_path, n, names, inputs, system_parameters[component],
                               extra_env=overlay)
        context = f"{fmu.model_identifier} in the C host, OpenBLAS kernel {label}:" + run.describe()
        assert rows is not None and rows.shape == (n, 1 + len(fmu.outputs)), "no complete output file" + context
        got = rows[:, 1:]
        assert np.array_equal(got, expected), first_differences(got, expected, fmu.outputs) + context
        assert run.returncode == 0, context


@ALL
def test_recorded_inputs_reproduce_the_closed_loop(component, host_fmus, fmpy_reference, closed_loop):
    """What the comparison above replays is the closed loop: fmpy's replay gives the master's outputs.

    This checks the test's own construction (which recorded row feeds which step),
    with fmpy alone. Exact, but for the time: the master passes t_k = k/2000 (k h
    exactly, rounded once), the replay ``k * 0.0005`` (as the host does), which
    differs in the last bit for some k (282 of the 2000 steps). The plant and the controller do not use the
    time; the excitation evaluates its signal at it, so after those steps its outputs
    may differ by that phase error (about 1e-14 of the amplitude); after every other
    step they must be identical.
    """
    fmu = host_fmus[component]
    _, _, replayed = fmpy_reference(component)
    recorded = closed_loop.outputs_of(component, fmu.outputs)
    if component != "excitation":
        assert np.array_equal(replayed, recorded), first_differences(replayed, recorded, fmu.outputs, LOOP_LABELS)
        return
    k = np.arange(closed_loop.n_steps)
    exact_step = Fraction(repr(STEP))  # the master's grid: t_k = k h with h the decimal step, rounded once
    same_time = np.array([step_time(i) == float(i * exact_step) for i in k.tolist()])
    assert 0 < (~same_time).sum() < len(k)
    assert np.array_equal(replayed[same_time], recorded[same_time]), \
        first_differences(replayed[same_time], recorded[same_time], fmu.outputs, LOOP_LABELS)
    scale = np.abs(recorded).max(axis=0)
    assert np.all(np.abs(replayed - recorded) <= 1e-13 * scale), \
        first_differences(replayed, recorded, fmu.outputs, LOOP_LABELS)


def test_a_failing_step_is_reported_with_function_and_step(host_fmus, run_host, tmp_path):
    """A NaN input: the plant discards the step; the host names the call and the step, logs the FMU's
    message and exits with status 1 (after fmi2Terminate and fmi2FreeInstance, which fmi2Discard allows)."""
    fmu = host_fmus["plant"]
    names = ["leg.force[1]"]
    inputs = np.zeros((10, 1))
    inputs[3, 0] = np.nan
    run, _, rows = _replay(run_host, fmu, tmp_path, 10, names, inputs)
    assert run.returncode == 1, run.describe()
    assert "fmi2DoStep(StewartPlatform) returned fmi2Discard at step 3" in run.stderr, run.describe()
    assert re.search(r"^\[StewartPlatform\] \w+ \S*: .*leg\.force\[1\].*not finite", run.stderr, re.M), \
        run.describe()
    assert rows is not None and len(rows) == 3, run.describe()


def test_cycles_of_the_closed_loop_never_abort(host_fmus, system_parameters, closed_loop, run_host):
    """Plant, controller and excitation connected as in the default system, in the master's order:
    100 cycles of instantiate, initialize, 20000 steps, terminate, free; exit status 0."""
    order = closed_loop.order
    index = {c: i for i, c in enumerate(order)}
    args = []
    for c in order:
        args += parameter_args(system_parameters[c], index[c])
    for src, output, dst, input_ in closed_loop.links:
        args += ["--connect", f"{index[src]}:{host_fmus[src].vr(output)}={index[dst]}:{host_fmus[dst].vr(input_)}"]
    run = run_host("cycles", "--step", repr(STEP), *args, CYCLES, CYCLE_STEPS,
                   *[host_fmus[c].spec for c in order], timeout=3600)
    assert run.returncode == 0, f"{CYCLES} cycles of {CYCLE_STEPS} steps:" + run.describe()
    summary = dict(item.split("=", 1) for item in run.stdout.split())
    assert (summary["cycles"], summary["steps"], summary["fmus"]) == (str(CYCLES), str(CYCLE_STEPS), "3"), \
        run.describe()
    print(run.stdout.strip())
