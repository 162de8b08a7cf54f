"""StewartPlatformNativeME outside Python: the model-exchange C host (``tests/hosts/fmi2_me_host.c``).

The host integrates the FMU itself (fixed-step RK4 or explicit Euler, events, the
calling sequence of :mod:`cosim.fmi.fmi2_me`'s fixed-step solver) in a process with an
empty environment. Properties:

- **the master's numbers**: the plant's inputs of the closed-loop run (``ladrc_500_500``,
  1 s at 2 kHz), replayed by the host and by the master's own model-exchange adapter
  (:class:`cosim.fmi.fmi2_me.ModelExchangeInstance`, driven step by step here with the
  same times) give the same doubles: the same FMU, the same calls, the same arithmetic
  (both without fused multiply-adds), so exact equality is the requirement; with 4 RK4
  substeps too;
- **the co-simulation plant's numbers**: one RK4 substep is ``StewartPlatformNative``'s
  method, within 1e-10 of the largest output (:data:`CS_TOLERANCE`); explicit Euler converges at
  first order (half the substep, half the error);
- **events**: on the bouncing ball (``tests/master/me_fmu``: state, time and step events)
  the host handles the events the master handles, at the same times, bit for bit;
- **misuse**: the host's ``misuse`` mode breaks every rule of model exchange that the
  native layer checks (``fmus/README.md``, "Misuse") and each call gets fmi2Error (a NaN
  input fmi2Discard) with the layer's message;
- **cycles**: instantiate, initialize, integrate, free, 20 times, ending alike.
"""
from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from anyhost_testkit import (REPO, STEP, HostFMU, first_differences, fmpy_replay, parameter_args, read_output_csv,
                             step_time, write_input_csv)

pytestmark = pytest.mark.fmu

ME = "StewartPlatformNativeME"
#: one RK4 substep against the co-simulation plant, relative to the largest output: the agreement
#: of the master's model-exchange run with that plant (measured 2.0e-11, on payload.acceleration[3])
CS_TOLERANCE = 1e-10
#: steps of the Euler convergence check (0.1 s)
EULER_STEPS = 200


def _extract(fmu: Path, folder: Path) -> tuple:
    from fmpy import read_model_description

    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    md = read_model_description(str(folder / "modelDescription.xml"), validate=False)
    ident = md.modelExchange.modelIdentifier
    return HostFMU("plant", folder, ident, md.guid, {v.name: v for v in md.modelVariables}), md


@pytest.fixture(scope="module")
def me_plant(tmp_path_factory):
    """``(HostFMU, model description)`` of StewartPlatformNativeME, built and extracted."""
    from stewart_cosim.native_fmus import build_native_fmu

    build = tmp_path_factory.mktemp("me_build")
    return _extract(build_native_fmu(ME, build), tmp_path_factory.mktemp("me_extracted") / ME)


@pytest.fixture(scope="module")
def ball(tmp_path_factory):
    """``(HostFMU, model description)`` of the bouncing ball, model exchange only."""
    sys.path.insert(0, str(REPO / "tests" / "master" / "me_fmu"))
    from build_ball import build_ball

    out = tmp_path_factory.mktemp("ball")
    return _extract(build_ball(out, ("me",)), out / "BouncingBall")


def me_args(fmu: HostFMU, md) -> list:
    """``FMU_DIR MODEL_ID GUID NX NZ`` as the host takes an FMU."""
    return [*fmu.replay_args, len(md.derivatives), int(md.numberOfEventIndicators or 0)]


def master_replay(fmu: HostFMU, md, parameters, names, inputs, outputs, substeps=1, n_steps=None, h=STEP):
    """The master's model-exchange adapter through the host's calling sequence: outputs ``(N, m)``
    and its events. Parameters one call each, set-up at 0, initialization; per step k the inputs of
    row k, ``fmi2DoStep(k h, h)`` (the adapter's integration), the outputs."""
    from cosim.fmi.fmi2_me import ModelExchangeInstance, ModelExchangeSettings

    by_vr = {v.valueReference: v for v in md.modelVariables}
    inst = ModelExchangeInstance("plant", md, str(fmu.directory), settings=ModelExchangeSettings(substeps=substeps))
    inst.instantiate()
    try:
        for kind, vr, value in parameters:
            inst.set_values([(by_vr[vr], value)])
        inst.setup_experiment(0.0)
        inst.enter_initialization_mode()
        inst.exit_initialization_mode()
        in_vars = [fmu.variables[n] for n in names]
        out_vars = [fmu.variables[n] for n in outputs]
        rows = np.asarray(inputs, dtype=float).tolist() if inputs is not None else [[]] * n_steps
        out = np.empty((len(rows), len(out_vars)))
        for k, row in enumerate(rows):
            if in_vars:
                inst.set_values(list(zip(in_vars, row)))
            inst.call("fmi2DoStep", float(k) * h, h, 1, time=float(k) * h)
            out[k] = inst.get_values(out_vars)
        events = list(inst.events)
        inst.terminate()
    finally:
        inst.free()
    return out, events


def host_replay(run_me_host, fmu, md, tmp_path, parameters, names, inputs, outputs, *options, h=STEP, n_steps=None):
    """The host's replay: ``(HostRun, rows (N, 1 + m) or None)``."""
    if inputs is not None:
        in_csv = write_input_csv(tmp_path / "in.csv", fmu, names, inputs)
        n_steps = len(inputs)
    else:  # no inputs: the time column alone, t_k = k h
        in_csv = tmp_path / "in.csv"
        in_csv.write_text("time\n" + "".join(f"{float(k) * h!r}\n" for k in range(n_steps)))
    out_csv = tmp_path / "out.csv"
    run = run_me_host("replay", *parameter_args(parameters), *options, *me_args(fmu, md), repr(h), n_steps,
                      in_csv, out_csv, *[str(fmu.vr(n)) for n in outputs])
    if not out_csv.exists():
        return run, None
    return run, read_output_csv(out_csv)[1]


@pytest.fixture(scope="module")
def plant_case(me_plant, system_parameters, fmpy_reference):
    """The ME plant, the master's parameters of the plant, the closed loop's plant inputs, its outputs."""
    fmu, md = me_plant
    names, inputs, _ = fmpy_reference("plant")
    outputs = fmu.outputs
    assert len(outputs) > 6 and names
    return fmu, md, system_parameters["plant"], names, inputs, outputs


@pytest.mark.parametrize("substeps", [1, 4], ids=["rk4-1-substep", "rk4-4-substeps"])
def test_the_host_gives_the_masters_model_exchange_numbers_bit_for_bit(run_me_host, plant_case, substeps, tmp_path):
    fmu, md, parameters, names, inputs, outputs = plant_case
    expected, events = master_replay(fmu, md, parameters, names, inputs, outputs, substeps=substeps)
    run, rows = host_replay(run_me_host, fmu, md, tmp_path, parameters, names, inputs, outputs,
                            "--substeps", substeps)
    context = run.describe()
    assert run.returncode == 0, context
    assert rows is not None and rows.shape == (len(inputs), 1 + len(outputs)), context
    assert np.array_equal(rows[:, 0], [step_time(k + 1) for k in range(len(inputs))]), context
    got = rows[:, 1:]
    assert np.abs(expected).max() > 0
    assert np.array_equal(got, expected), first_differences(got, expected, outputs, ("host", "master")) + context
    assert [kind for _, kind in events] == ["initial"]  # the plant has no events of its own


def test_one_rk4_substep_gives_the_co_simulation_plants_numbers(run_me_host, plant_case, native_cs_plant, tmp_path):
    """Within CS_TOLERANCE of the largest output (the host equals the master's run, above, which
    differs from the co-simulation plant by as much)."""
    fmu, md, parameters, names, inputs, outputs = plant_case
    cs = fmpy_replay(native_cs_plant, parameters, names, inputs, outputs)
    run, rows = host_replay(run_me_host, fmu, md, tmp_path, parameters, names, inputs, outputs)
    assert run.returncode == 0, run.describe()
    worst = np.max(np.abs(rows[:, 1:] - cs)) / np.abs(cs).max()
    assert worst <= CS_TOLERANCE, worst


def test_explicit_euler_converges_at_first_order(run_me_host, plant_case, tmp_path):
    """The first EULER_STEPS steps with 16 and 32 Euler substeps against RK4 with 4: halving the
    substep halves Euler's error (ratio 2 within 10 %); RK4 at 4 substeps is 1e-5 of that error
    or less, so it serves as the exact solution."""
    fmu, md, parameters, names, inputs, outputs = plant_case
    inputs = inputs[:EULER_STEPS]
    ref, _ = master_replay(fmu, md, parameters, names, inputs, outputs, substeps=4)
    errors = []
    for n in (16, 32):
        run, rows = host_replay(run_me_host, fmu, md, tmp_path, parameters, names, inputs, outputs,
                                "--method", "euler", "--substeps", n)
        assert run.returncode == 0, run.describe()
        errors.append(np.max(np.abs(rows[:, 1:] - ref)) / np.abs(ref).max())
    assert 0 < errors[1] < errors[0]
    assert 1.8 <= errors[0] / errors[1] <= 2.2, errors


@pytest.fixture(scope="module")
def native_cs_plant(tmp_path_factory):
    from fmpy import read_model_description

    from stewart_cosim.native_fmus import build_native_fmu

    folder = tmp_path_factory.mktemp("cs_plant") / "StewartPlatformNative"
    with zipfile.ZipFile(build_native_fmu("StewartPlatformNative", tmp_path_factory.mktemp("cs_build"))) as z:
        z.extractall(folder)
    md = read_model_description(str(folder / "modelDescription.xml"), validate=False)
    return HostFMU("plant", folder, "StewartPlatformNative", md.guid, {v.name: v for v in md.modelVariables})


def test_the_ball_has_the_masters_events_and_numbers(run_me_host, ball, tmp_path):
    """State events (bisection to 1e-10 s), the kick (a time event at 0.3 s) and the h_mark step
    event, 2 s at 10 ms with 4 substeps: the master's event list and outputs, exactly."""
    fmu, md = ball
    h, n = 0.01, 200
    expected, events = master_replay(fmu, md, [], [], None, ["h", "v"], substeps=4, n_steps=n, h=h)
    run, rows = host_replay(run_me_host, fmu, md, tmp_path, [], [], None, ["h", "v"], "--substeps", 4,
                            "--events", tmp_path / "events.csv", "--out-integer", fmu.vr("bounces"), h=h, n_steps=n)
    assert run.returncode == 0, run.describe()
    lines = (tmp_path / "events.csv").read_text().splitlines()
    assert lines[0] == "time,kind"
    got_events = [(float(t), kind) for t, kind in (line.split(",") for line in lines[1:])]
    assert got_events == events, (got_events, events)
    kinds = [k for _, k in events]
    assert kinds.count("time") == 1 and kinds.count("step") == 1 and kinds.count("state") >= 4, kinds
    assert np.array_equal(rows[:, 1:3], expected), first_differences(rows[:, 1:3], expected, ["h", "v"])
    assert rows[-1, 3] == kinds.count("state")  # the bounce counter


@pytest.mark.parametrize("which", ["plant", "ball"])
def test_misuse_is_refused_with_the_layers_messages(run_me_host, me_plant, ball, which):
    fmu, md = me_plant if which == "plant" else ball
    options = ["--nan-input", fmu.vr("leg.force[1]")] if which == "plant" else []
    run = run_me_host("misuse", *options, *me_args(fmu, md))
    assert run.returncode == 0, run.describe()
    cases = run.stdout.split("\n")
    assert not [c for c in cases if c.startswith("FAILED")], run.describe()
    assert sum(c.startswith("ok ") for c in cases) == (10 if which == "plant" else 9), run.describe()
    for fragment in ("fmi2GetDerivatives is not allowed in the instantiated state",
                     "fmi2SetContinuousStates is not allowed in event mode",
                     "fmi2DeSerializeFMUstate: refused: the bytes were altered"):
        assert fragment in run.stderr, run.describe()


def test_cycles_end_alike(run_me_host, me_plant):
    fmu, md = me_plant
    run = run_me_host("cycles", "--set", f"{fmu.vr('leg.force[1]')}=0.5", 20, 2000, *me_args(fmu, md), repr(STEP))
    assert run.returncode == 0, run.describe()
    summary = dict(item.split("=", 1) for item in run.stdout.split())
    assert summary["cycles"] == "20" and summary["derivatives"] == str(20 * 2000 * 4), run.describe()
