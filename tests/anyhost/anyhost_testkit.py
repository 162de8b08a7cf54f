"""Helpers of the any-host tests: the C host's runs, its input and output files, the fmpy reference.

``tests/hosts/fmi2_host.c`` is told everything on its command line (it reads no
model description): :class:`HostFMU` holds what it is told about an FMU,
:func:`parameter_args` turns parameters into its ``--set*`` options,
:func:`write_input_csv` and :func:`read_output_csv` are its file formats, and
:func:`fmpy_replay` makes fmpy's ``FMU2Slave`` go through the very calling sequence of
its ``replay`` mode, so that both must give the same doubles.
"""
from __future__ import annotations

import os
import sys
import sysconfig
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

REPO = Path(__file__).resolve().parents[2]
HOST_SOURCE = REPO / "tests" / "hosts" / "fmi2_host.c"
#: the model-exchange host (tests/hosts/fmi2_me_host.c)
ME_HOST_SOURCE = REPO / "tests" / "hosts" / "fmi2_me_host.c"
#: the flags every C host is compiled with (and the FMI headers fmpy ships, :func:`compile_host`)
HOST_FLAGS = ("-O2", "-std=c99", "-Wall", "-Wextra", "-Werror")

#: component name in the default system -> model identifier
COMPONENTS = {"plant": "StewartPlatform", "controller": "LADRC", "excitation": "BaseExcitation"}
#: the communication step of the closed loop and of every replay [s]
STEP = 5e-4
#: the parameter set of the closed-loop run that records the FMUs' inputs
PARAMETER_SET = "ladrc_500_500"
#: its length: 1 s at 2 kHz
LOOP_STEPS = 2000

#: development aid (see conftest.py): the libpython to preload into the host's children
PRELOAD_VARIABLE = "STEWART_ANYHOST_PRELOAD"

#: (FMI type, value reference, value), in the order the master applies them
Parameter = Tuple[str, int, Any]


def compile_host(source: Path, exe: Path, extra_flags: Sequence[str] = (), fmi: str = "2") -> Path:
    """Compile a C host of ``tests/hosts`` into ``exe`` with :data:`HOST_FLAGS` and ``extra_flags``.

    Raises
    ------
    AssertionError
        With the command and the compiler's output, if it fails.
    FileNotFoundError
        No ``cc`` on ``PATH`` (callers skip).
    """
    import shutil
    import subprocess

    import fmpy

    cc = shutil.which("cc")
    if cc is None:
        raise FileNotFoundError("no C compiler ('cc') on PATH")
    include = Path(fmpy.__file__).parent / "c-code"
    assert (include / f"fmi{fmi}FunctionTypes.h").is_file(), f"fmpy ships no FMI {fmi} headers in {include}"
    cmd = [cc, *HOST_FLAGS, *extra_flags, f"-I{include}", str(source), "-o", str(exe), "-ldl", "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, f"compiling {source.name} failed:\n{' '.join(cmd)}\n{proc.stdout}{proc.stderr}"
    return exe


def step_time(k: int) -> float:
    """t_k as the host computes it: ``(double)k * h``."""
    return float(k) * STEP


def libm_env() -> Dict[str, str]:
    """``GLIBC_TUNABLES`` if this process has it, for the host's environment.

    It can switch glibc's libm to other code for the same function (``hwcaps=-AVX2,-FMA``
    selects sin, cos, exp and log without fused multiply-adds, which differ from the FMA
    code in the last bit for some arguments). The FMUs' numbers are the same in every host
    that runs the same libm code, so the host gets what the test process runs with;
    unset, the host's environment stays empty.
    """
    value = os.environ.get("GLIBC_TUNABLES")
    return {"GLIBC_TUNABLES": value} if value else {}


def child_env() -> Dict[str, str]:
    """The host's environment: empty, unless the development aid is switched on."""
    preload = os.environ.get(PRELOAD_VARIABLE)
    if not preload:
        return {}
    return {"LD_PRELOAD": preload, "PYTHONHOME": sys.base_prefix,
            "PYTHONPATH": sysconfig.get_paths()["purelib"]}


@dataclass(frozen=True)
class HostRun:
    """One run of the C host: what it was asked and what it said."""

    argv: Tuple[str, ...]
    returncode: int
    stdout: str
    stderr: str
    env: Dict[str, str] = field(default_factory=dict)

    def describe(self, limit: int = 6000) -> str:
        """The command, environment, exit status, stdout and (the end of) stderr, for assertion messages."""
        cmd = " ".join(self.argv)
        if len(cmd) > 800:
            cmd = cmd[:400] + " ... " + cmd[-400:]
        err = self.stderr if len(self.stderr) <= limit else "...\n" + self.stderr[-limit:]
        status: Any = self.returncode
        if status < 0:
            status = f"{status} (killed by signal {-status})"
        elif status == 134:
            status = "134 (SIGABRT)"
        return (f"\n  command: {cmd}\n  environment: {self.env or '{} (empty)'}\n  exit status: {status}"
                f"\n  stdout: {self.stdout.strip()[-2000:] or '(empty)'}\n  stderr:\n{err.rstrip() or '(empty)'}")


@dataclass(frozen=True)
class HostFMU:
    """An extracted FMU and what the C host is told about it on its command line."""

    component: str  #: component name in the default system
    directory: Path  #: the extracted FMU
    model_identifier: str
    guid: str
    variables: Dict[str, Any]  #: name -> fmpy ModelVariable

    @property
    def spec(self) -> str:
        """``DIR:MODEL_ID:GUID``, as the host's ``cycles`` mode takes an FMU."""
        return f"{self.directory}:{self.model_identifier}:{self.guid}"

    @property
    def replay_args(self) -> List[str]:
        """``FMU_DIR MODEL_ID GUID``, as the host's ``replay`` and ``time`` modes take an FMU."""
        return [str(self.directory), self.model_identifier, self.guid]

    def vr(self, name: str) -> int:
        return self.variables[name].valueReference

    def names(self, causality: str) -> List[str]:
        """Real variables of a causality, in value-reference order."""
        vs = [v for v in self.variables.values() if v.causality == causality and v.type == "Real"]
        return [v.name for v in sorted(vs, key=lambda v: v.valueReference)]

    @property
    def outputs(self) -> List[str]:
        return self.names("output")


@dataclass(frozen=True)
class ClosedLoop:
    """The default system run closed loop by our master, and how it is wired."""

    result: np.ndarray  #: structured array, every output, rows t_0 .. t_N
    order: List[str]  #: Gauss-Seidel stepping order
    links: List[Tuple[str, str, str, str]]  #: (source component, output, target component, input)
    n_steps: int

    def inputs_of(self, component: str) -> Tuple[List[str], np.ndarray]:
        """The connected inputs of ``component`` and their values before each doStep k, ``(N, n)``.

        In the Gauss-Seidel loop a component steps after the components before it in
        :attr:`order`: before its step k it is given their outputs after their step k
        (the recorded row k+1), and the outputs of the later ones after their step
        k-1 (row k), as the master does.
        """
        names, columns = [], []
        me = self.order.index(component)
        for src, output, dst, input_ in self.links:
            if dst != component:
                continue
            first = 1 if self.order.index(src) < me else 0
            names.append(input_)
            columns.append(self.result[f"{src}.{output}"][first:first + self.n_steps])
        values = np.column_stack(columns) if columns else np.zeros((self.n_steps, 0))
        return names, values

    def outputs_of(self, component: str, names: Sequence[str]) -> np.ndarray:
        """The recorded outputs after each step, rows t_1 .. t_N, ``(N, len(names))``."""
        return np.column_stack([self.result[f"{component}.{n}"][1:] for n in names])


def parameter_args(parameters: Sequence[Parameter], index: Optional[int] = None) -> List[str]:
    """The host's ``--set*`` options for ``parameters`` (``index``: the cycles mode's ``I:`` prefix).

    Reals are written with ``repr``, which ``strtod`` reads back to the same double.
    """
    option = {"Real": "--set", "Integer": "--set-integer", "Boolean": "--set-boolean", "String": "--set-string"}
    prefix = "" if index is None else f"{index}:"
    args = []
    for kind, vr, value in parameters:
        if kind == "Real":
            text = repr(float(value))
        elif kind == "Boolean":
            text = "true" if value else "false"
        elif kind == "Integer":
            text = str(int(value))
        else:
            text = str(value)
        args += [option[kind], f"{prefix}{vr}={text}"]
    return args


def write_input_csv(path: Path, fmu: HostFMU, names: Sequence[str], values: np.ndarray) -> Path:
    """The replay's input file: ``time,<vr>:<name>,...``, one row per step (t_k, inputs before doStep k)."""
    with open(path, "w") as f:
        f.write(",".join(["time"] + [f"{fmu.vr(n)}:{n}" for n in names]) + "\n")
        for k, row in enumerate(np.asarray(values, dtype=float).tolist()):
            f.write(",".join([repr(step_time(k))] + [repr(x) for x in row]) + "\n")
    return path


def read_output_csv(path: Path) -> Tuple[List[str], np.ndarray]:
    """The replay's output file: header fields and the rows as float64 (each ``%.17g`` text read by ``float``)."""
    lines = Path(path).read_text().splitlines()
    header = lines[0].split(",")
    rows = [[float(x) for x in line.split(",")] for line in lines[1:] if line]
    return header, np.array(rows, dtype=float).reshape(len(rows), len(header))


def fmpy_replay(fmu: HostFMU, parameters: Sequence[Parameter], input_names: Sequence[str], inputs: np.ndarray,
                output_names: Sequence[str]) -> np.ndarray:
    """Run ``fmu`` under fmpy's ``FMU2Slave`` exactly as the host's ``replay`` mode does; outputs ``(N, m)``.

    fmi2Instantiate (logging on, not visible), the parameters one call each in the
    given order, fmi2SetupExperiment (start 0, no tolerance, no stop time), enter and
    exit initialization mode; per step k: fmi2SetReal(inputs row k) if there are any,
    fmi2DoStep(k*h, h, true), fmi2GetReal(outputs); fmi2Terminate, fmi2FreeInstance.
    """
    from fmpy.fmi2 import FMU2Slave

    in_vrs = [fmu.vr(n) for n in input_names]
    out_vrs = [fmu.vr(n) for n in output_names]
    rows = np.asarray(inputs, dtype=float).tolist()
    slave = FMU2Slave(guid=fmu.guid, unzipDirectory=str(fmu.directory), modelIdentifier=fmu.model_identifier,
                      instanceName=fmu.model_identifier)
    slave.instantiate(visible=False, loggingOn=True)
    setters = {"Real": slave.setReal, "Integer": slave.setInteger, "Boolean": slave.setBoolean,
               "String": slave.setString}
    ok = False
    try:
        for kind, vr, value in parameters:
            setters[kind]([vr], [value])
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        out = np.empty((len(rows), len(out_vrs)))
        for k, row in enumerate(rows):
            if in_vrs:
                slave.setReal(in_vrs, row)
            slave.doStep(currentCommunicationPoint=step_time(k), communicationStepSize=STEP)
            out[k] = slave.getReal(out_vrs)
        slave.terminate()
        ok = True
    finally:
        if ok:
            slave.freeInstance()
    return out


# --------------------------------------------------------------------------- the C host's misuse mode
#: the Python FMUs (the others the project builds are native)
PYTHON_FMUS = ("StewartPlatform", "LADRC", "BaseExcitation")
#: an input that takes a NaN, per FMU (the excitation has none; an FMU not named here: its first Real input)
MISUSE_NAN_INPUT = {"StewartPlatform": "base.acceleration[2]", "LADRC": "reference[3]",
                    "StewartPlatformNative": "leg.force[4]", "LADRCNative": "payload.pose[6]"}
#: a Real parameter value that fmi2ExitInitializationMode must refuse, per model (the excitation's
#: parameters are checked only for the signal that uses them; its default signal is none)
BAD_PARAMETER = {"StewartPlatform": ("payload.mass", -1.0), "LADRC": ("omega_o", 0.0)}
#: the cases of the C host's misuse mode that run on every FMU
HOST_CASES = ("step-before-initialization", "initialization-twice", "fixed-parameter-in-step-mode",
              "unknown-value-reference", "step-size-not-positive", "communication-point-off-the-fmus-time",
              "calls-after-terminate", "reset-then-a-new-run", "fmu-state-round-trip", "wrong-guid",
              "free-in-every-state", "instances-side-by-side")


def misuse_args(folder: Path, md) -> List[str]:
    """The C host's misuse options and FMU arguments for the FMU in ``folder``, from its model description.

    ``--can-get-set-state`` and ``--can-serialize-state`` from the ``CoSimulation`` element's
    attributes; ``--refuses-altered-states`` for the native FMUs only (their layer checksums the
    serialized state; the Python layer hands the bytes to the slave, which may take them);
    ``--nan-input`` the input of :data:`MISUSE_NAN_INPUT` or the first Real input; ``--bad-parameter``
    from :data:`BAD_PARAMETER` by the model's base name; ``--outputs`` every Real output.
    """
    ident = md.coSimulation.modelIdentifier
    reals = sorted((v for v in md.modelVariables if v.type == "Real"), key=lambda v: v.valueReference)
    outputs = [v.valueReference for v in reals if v.causality == "output"]
    fixed = next(v for v in reals if v.causality == "parameter" and v.variability == "fixed")
    inputs = [v for v in reals if v.causality == "input"]
    args = ["--outputs", ",".join(map(str, outputs)), "--fixed-parameter", f"{fixed.valueReference}:{fixed.name}"]
    if inputs:
        name = MISUSE_NAN_INPUT.get(ident, inputs[0].name)
        args += ["--nan-input", f"{next(v.valueReference for v in inputs if v.name == name)}:{name}"]
    base = _base_model(ident)
    if base in BAD_PARAMETER:
        name, value = BAD_PARAMETER[base]
        args += ["--bad-parameter", f"{next(v.valueReference for v in reals if v.name == name)}={value!r}"]
    if md.coSimulation.canGetAndSetFMUstate:
        args.append("--can-get-set-state")
    if md.coSimulation.canSerializeFMUstate:
        args.append("--can-serialize-state")
    if ident not in PYTHON_FMUS:
        args.append("--refuses-altered-states")
    return args + [str(folder), md.coSimulation.modelIdentifier, md.guid]


def expected_host_cases(md) -> set:
    """The cases of the misuse mode that must end "ok" on the FMU (the others are skipped, saying why)."""
    cases = set(HOST_CASES)
    if any(v.causality == "input" and v.type == "Real" for v in md.modelVariables):
        cases |= {"nan-input", "nan-input-then-terminate"}
    if _base_model(md.coSimulation.modelIdentifier) in BAD_PARAMETER:
        cases.add("bad-parameter")
    return cases


def _base_model(ident: str) -> str:
    """The Python model an FMU is a build of (``LADRCVendor`` -> ``LADRC``)."""
    return ident.replace("Native", "").replace("Vendor", "")


def first_differences(got: np.ndarray, expected: np.ndarray, names: Sequence[str],
                      labels: Tuple[str, str] = ("host", "fmpy"), limit: int = 8) -> str:
    """Where two arrays of the same shape differ, bitwise: how many, and the first ``limit``."""
    got, expected = np.ascontiguousarray(got, dtype=float), np.ascontiguousarray(expected, dtype=float)
    same = got.view(np.uint64) == expected.view(np.uint64)
    rows, cols = np.nonzero(~same)
    lines = [f"{len(rows)} of {same.size} values differ"]
    for r, c in list(zip(rows, cols))[:limit]:
        lines.append(f"  step {r} ({names[c]}): {labels[0]} {got[r, c]!r}, {labels[1]} {expected[r, c]!r}, "
                     f"difference {got[r, c] - expected[r, c]!r}")
    return "\n".join(lines)
