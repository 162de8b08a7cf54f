"""C code for the plant's nonlinear dynamics, generated from this package's numpy model.

The numpy physics (:mod:`.dynamics`, :mod:`.kinematics`, :mod:`.rotations`) stays
the reference and is not rewritten: :func:`symbolic_dynamics` builds a
:class:`~stewart_model.dynamics.Dynamics` whose constants are CasADi ``SX``
symbols held in numpy object arrays, and the very same numpy code is traced
(``@``, broadcasting, ``np.sqrt`` and friends dispatch to ``SX``). The traced
expressions become self-contained C (no CasADi runtime) with
``casadi.CodeGenerator``. The physical parameters are run-time inputs of the
generated functions: one flat vector ``params`` in the order of
:data:`~stewart_model.parameter_table.PLATFORM_PARAMETERS`, each array row-major
(:func:`params_vector`), the plant FMU's parameter order.

Generated functions (CasADi calling convention, ``int f(const double **arg,
double **res, int *iw, double *w, int mem)``; ``fmus/native/plant_core.h`` wraps
them in plain C functions):

``stewart_derivative(X[12], base_pose[6], base_vel[6], base_acc[6], Fa[6], wrench[6], params[81]) -> Xdot[12]``
    :meth:`Dynamics.derivative <stewart_model.dynamics.Dynamics.derivative>`.
``stewart_outputs(X[12], base_pose[6], base_vel[6], base_acc[6], Fa[6], wrench[6], params[81]) -> y[30]``
    :meth:`Dynamics.outputs <stewart_model.dynamics.Dynamics.outputs>`.
``stewart_home_mass_hp(params[81]) -> M[36], Hp[36]``
    The mass matrix and ``H_p`` at the home pose (payload and base at home), both
    row-major; what the controller's decoupling ``B = M^-1 H_p`` needs
    (``stewart_ladrc.decoupling``; scale the payload's mass and inertia in
    ``params`` first).
``stewart_tangent(X[12], u[30], params[81], seed[42]) -> dXdot[12], dy[30]``
    The directional derivative of ``(Dynamics.derivative, Dynamics.outputs)`` at
    ``(X, u)`` along ``seed`` (forward-mode automatic differentiation of the same
    traced expressions): with ``seed`` the unit vector ``e_j`` it is column ``j`` of
    ``[A B; C D]``, so 42 calls give the linearization that
    :func:`~stewart_model.linearize.linearize` takes by the complex step. ``u`` is
    the continuous model's input vector of :mod:`.linearize` (leg forces, wrench,
    base pose, velocity, acceleration). One function per column costs 8.7k
    operations; the full Jacobian as one function would cost 81k.

``Dynamics.derivative`` and ``Dynamics.outputs`` are traced as they are; their
``np.linalg.solve(M, rhs)`` (numpy cannot solve object arrays) becomes a Cholesky
factorisation written out symbolically (:func:`_cholesky_solve`; ``M`` is symmetric
positive definite). Measured against the numpy model (``np.linalg.solve``, LU with partial
pivoting) it agrees as well as float64 allows (the rhs sums leg forces that largely
cancel; numpy's own error there reaches 2e-13 of a 3-vector); CasADi's ``solve``
(QR without pivoting) agreed 2.7 times less well and costs 15 % more operations.

Also here, for the plant FMU: :class:`PlantCore` (the ctypes binding of the compiled library, which checks that
it was generated for this package's parameter table). Compiling the generated C with
``fmus/native/plant_core.c`` is the application's job (``stewart_cosim.build.compile_plant_core``):
this package imports nothing of the master or of the application.

Generating needs CasADi (``pip install casadi``), at build time only: this module
imports it when it generates, so the FMUs, which bundle the package, run without
it. Command line::

    python -m stewart_model.codegen OUTDIR

writes ``OUTDIR/stewart_plant_gen.c``, ``stewart_plant_gen.h`` (CasADi's header,
with the work-array sizes) and ``stewart_plant_gen_layout.h`` (the parameter layout,
checked by ``plant_core.c`` and :class:`PlantCore`).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Dict, List, Mapping, Sequence

import numpy as np

from .dynamics import N_OUTPUT, N_STATE, BaseMotion, Dynamics
from .kinematics import inverse_kinematics
from .parameter_table import PLATFORM_PARAMETERS, platform_values, scalar_names
from .params import Platform

__all__ = ["N_PARAMS", "GENERATED_NAME", "FUNCTION_NAMES", "LIBRARY_STEM", "STATUS", "GeneratedCode", "PlantCore",
           "PlantCoreError", "param_slices", "param_names", "params_vector", "symbolic_dynamics", "build_functions",
           "generate", "main"]

#: number of scalars in ``params`` (PLATFORM_PARAMETERS flattened row-major)
N_PARAMS = sum(int(np.prod(p.shape, dtype=int)) for p in PLATFORM_PARAMETERS)
#: stem of the generated files
GENERATED_NAME = "stewart_plant_gen"
#: the generated functions, in the order they are written
FUNCTION_NAMES = ("stewart_derivative", "stewart_outputs", "stewart_home_mass_hp", "stewart_tangent")

#: inputs of the state functions: name and length
STATE_INPUTS = (("X", N_STATE), ("base_pose", 6), ("base_vel", 6), ("base_acc", 6), ("Fa", 6), ("wrench", 6),
                ("params", N_PARAMS))


def _casadi():
    try:
        import casadi
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("generating the plant's C code needs CasADi (pip install casadi); "
                          "nothing at run time does, the numpy plant works without it") from e
    return casadi


@contextlib.contextmanager
def _numpy_mode(ca):
    """CasADi >= 3.7 warns when numpy functions meet SX values; the tracing here relies on
    exactly that legacy dispatch (np.sqrt(SX) -> SX.sqrt), so silence it while tracing."""
    get = getattr(ca.GlobalOptions, "getNumpyMode", None)
    if get is None:
        yield
        return
    old = get()
    ca.GlobalOptions.setNumpyMode(-1)
    try:
        yield
    finally:
        ca.GlobalOptions.setNumpyMode(old)


def param_slices() -> Dict[str, slice]:
    """``{parameter name: slice of params}`` in PLATFORM_PARAMETERS order.

    Examples
    --------
    >>> s = param_slices()
    >>> s["payload.mass"], s["gravity"]
    (slice(39, 40, None), slice(78, 81, None))
    """
    out, k = {}, 0
    for spec in PLATFORM_PARAMETERS:
        n = int(np.prod(spec.shape, dtype=int))
        out[spec.name] = slice(k, k + n)
        k += n
    return out


def params_vector(platform: Platform) -> np.ndarray:
    """A platform's ``params`` vector: PLATFORM_PARAMETERS flattened row-major, shape (N_PARAMS,).

    The same numbers, in the same order, as the plant FMU's parameter block.
    """
    vals = platform_values(platform)
    return np.concatenate([np.ravel(vals[spec.name]) for spec in PLATFORM_PARAMETERS]).astype(float)


def _obj(x, shape) -> np.ndarray:
    """SX column -> numpy object array of SX scalars with ``shape`` (row-major).

    Scalars (``shape == ()``) become arrays of shape (1,), which broadcast like
    scalars in every operation of the traced code: a bare ``SX`` would turn the array
    it multiplies into one SX matrix (``SX * ndarray``), and a 0-d array decays to a
    bare ``SX`` after one operation (``-m``, numpy returns scalars from 0-d arrays).
    """
    shape = (1,) if shape == () else shape
    n = int(np.prod(shape, dtype=int))
    a = np.empty(n, dtype=object)
    for i in range(n):
        a[i] = x[i]
    return a.reshape(shape)


#: what Dynamics.__init__ sets; symbolic_dynamics sets the same (checked)
_DYNAMICS_ATTRIBUTES = {"platform", "b", "p", "home", "m", "r0", "I_P", "k", "c", "l0", "mu", "md", "du", "dd", "It",
                        "g", "has_gravity"}


def symbolic_dynamics(params) -> Dynamics:
    """A :class:`Dynamics` whose constants are entries of the symbolic vector ``params``.

    Mirrors ``Dynamics.__init__`` (bypassing :class:`Platform`'s validation, which
    needs numbers): the same attributes from the same parameters, the derived
    ``It = upper_inertia_transverse + lower_inertia_transverse``, and
    ``has_gravity = True`` so that gravity enters symbolically (with ``g = 0`` its
    terms add exact zeros). ``platform`` is None: nothing in the traced methods uses it.

    Parameters
    ----------
    params : casadi.SX, shape (N_PARAMS, 1)

    Returns
    -------
    Dynamics
        Attributes are numpy object arrays of ``SX`` (shape (1,) for the scalars).
    """
    if params.shape != (N_PARAMS, 1):
        raise ValueError(f"params must be a {N_PARAMS}x1 SX column, got shape {params.shape}")
    sl = param_slices()
    spec = {s.name: s.shape for s in PLATFORM_PARAMETERS}

    def get(name):
        return _obj(params[sl[name].start:sl[name].stop], spec[name])

    dyn = Dynamics.__new__(Dynamics)
    dyn.platform = None
    dyn.b = get("geometry.base_joint")
    dyn.p = get("geometry.payload_joint")
    dyn.home = get("geometry.home_position")
    dyn.m = get("payload.mass")
    dyn.r0 = get("payload.com")
    dyn.I_P = get("payload.inertia")
    dyn.k = get("leg.stiffness")
    dyn.c = get("leg.damping")
    dyn.l0 = get("leg.free_length")
    dyn.mu = get("leg.upper.mass")
    dyn.md = get("leg.lower.mass")
    dyn.du = get("leg.upper.com_distance")
    dyn.dd = get("leg.lower.com_distance")
    dyn.It = get("leg.upper.inertia_transverse") + get("leg.lower.inertia_transverse")
    dyn.g = get("gravity")
    dyn.has_gravity = True
    return dyn


def _check_mirror():
    """Refuse to generate if Dynamics.__init__ gained or lost an attribute since
    symbolic_dynamics was written (the generated C would silently miss it)."""
    ref = set(vars(Dynamics(Platform.from_calibration())))
    if ref != _DYNAMICS_ATTRIBUTES:
        raise RuntimeError(
            "stewart_model.codegen.symbolic_dynamics mirrors Dynamics.__init__, which now sets "
            f"{sorted(ref ^ _DYNAMICS_ATTRIBUTES)} differently; update symbolic_dynamics and _DYNAMICS_ATTRIBUTES")


def _cholesky_solve(ca, M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``M x = b`` for a symmetric positive definite (n, n) object array of SX.

    Cholesky ``M = L L^T`` (lower triangle of M only), then forward and back
    substitution, written out in the usual loop order.
    """
    n = M.shape[0]
    L = np.empty((n, n), dtype=object)
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s = s - L[j, k] * L[j, k]
        L[j, j] = ca.sqrt(s)
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s = s - L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    y = np.empty(n, dtype=object)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s = s - L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n, dtype=object)
    for i in reversed(range(n)):
        s = y[i]
        for k in range(i + 1, n):
            s = s - L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


def _solve(ca, M, rhs, method: str):
    if method == "cholesky":
        return _cholesky_solve(ca, M, rhs)
    if method == "casadi":
        sol = ca.solve(ca.vertcat(*[ca.horzcat(*row) for row in M]), ca.vertcat(*rhs))
        return _obj(sol, (M.shape[0],))
    raise ValueError(f"unknown solver {method!r}: expected 'cholesky' or 'casadi'")


class _NumpyWithSymbolicSolve:
    """numpy, except ``linalg.solve``: what :mod:`.dynamics` sees as ``np`` while it is traced."""

    def __init__(self, solve):
        self.linalg = SimpleNamespace(solve=solve)

    def __getattr__(self, name):
        return getattr(np, name)


@contextlib.contextmanager
def _symbolic_solve(ca, method: str):
    """Trace ``Dynamics.derivative`` and ``Dynamics.outputs`` themselves: their one
    ``np.linalg.solve(M, rhs)`` becomes :func:`_solve` (numpy cannot solve object
    arrays). Rebinds the name ``np`` of the module :mod:`.dynamics` alone, for the
    duration of the trace (generation is a build step: single-threaded)."""
    from . import dynamics

    if method not in ("cholesky", "casadi"):
        raise ValueError(f"unknown solver {method!r}: expected 'cholesky' or 'casadi'")
    dynamics.np = _NumpyWithSymbolicSolve(lambda M, b: _solve(ca, M, b, method))
    try:
        yield
    finally:
        dynamics.np = np


def _col(a) -> "object":
    ca = _casadi()
    return ca.vertcat(*[ca.SX(x) for x in np.ravel(a)])


def build_functions(solver: str = "cholesky", cse: bool = True) -> Dict[str, "object"]:
    """The CasADi functions that :func:`generate` writes as C.

    Parameters
    ----------
    solver : {'cholesky', 'casadi'}
        How ``M nu_dot = rhs`` is solved: the symbolic Cholesky factorisation
        (default), or ``casadi.solve`` (QR without pivoting).
    cse : bool
        Common-subexpression elimination (CasADi's ``cse`` option).

    Returns
    -------
    dict
        ``{name: casadi.Function}`` for the names in :data:`FUNCTION_NAMES`.
    """
    ca = _casadi()
    _check_mirror()
    opts = {"cse": bool(cse)}
    with _numpy_mode(ca):
        sym = {name: ca.SX.sym(name, n) for name, n in STATE_INPUTS}
        dyn = symbolic_dynamics(sym["params"])
        X = _obj(sym["X"], (N_STATE,))
        base = BaseMotion(_obj(sym["base_pose"], (6,)), _obj(sym["base_vel"], (6,)), _obj(sym["base_acc"], (6,)))
        Fa, wrench = _obj(sym["Fa"], (6,)), _obj(sym["wrench"], (6,))
        with _symbolic_solve(ca, solver):
            xdot = dyn.derivative(X, base, Fa, wrench)
            y = dyn.outputs(X, base, Fa, wrench)
        if xdot.shape != (N_STATE,) or y.shape != (N_OUTPUT,):
            raise RuntimeError(f"traced derivative and outputs have shapes {xdot.shape} and {y.shape}, "
                               f"expected ({N_STATE},) and ({N_OUTPUT},)")
        names_in = [name for name, _ in STATE_INPUTS]
        args = [sym[n] for n in names_in]
        f_der = ca.Function("stewart_derivative", args, [_col(xdot)], names_in, ["Xdot"], opts)
        f_out = ca.Function("stewart_outputs", args, [_col(y)], names_in, ["y"], opts)
        # home pose: Dynamics.mass_matrix(0) and inverse_kinematics(geometry, 0).Hp
        p = sym["params"]
        dyn_h = symbolic_dynamics(p)
        Mh = dyn_h.mass_matrix(np.zeros(6))
        geom = SimpleNamespace(base_joints=dyn_h.b, payload_joints=dyn_h.p, home_position=dyn_h.home)
        Hp = inverse_kinematics(geom, np.zeros(6)).Hp
        f_home = ca.Function("stewart_home_mass_hp", [p], [_col(Mh), _col(Hp)], ["params"], ["M", "Hp"], opts)
        # the linearization's columns: forward derivatives along a seed of (X, u), u in linearize's order
        z = ca.vertcat(sym["X"], sym["Fa"], sym["wrench"], sym["base_pose"], sym["base_vel"], sym["base_acc"])
        u = z[N_STATE:]
        seed = ca.SX.sym("seed", z.shape[0])
        dz = ca.jtimes(ca.vertcat(_col(xdot), _col(y)), z, seed)
        tangent = ca.Function("stewart_tangent_of_z", [z, p, seed], [dz[:N_STATE], dz[N_STATE:]])
        Xs, us = ca.SX.sym("X", N_STATE), ca.SX.sym("u", u.shape[0])
        dX, dy = tangent(ca.vertcat(Xs, us), p, seed)
        f_tan = ca.Function("stewart_tangent", [Xs, us, p, seed], [dX, dy], ["X", "u", "params", "seed"],
                            ["dXdot", "dy"], opts)
    return {"stewart_derivative": f_der, "stewart_outputs": f_out, "stewart_home_mass_hp": f_home,
            "stewart_tangent": f_tan}


@dataclass(frozen=True)
class GeneratedCode:
    """What :func:`generate` wrote and how long it took."""

    source: Path  #: the C file
    header: Path  #: its header (declarations of the generated functions, work-array sizes)
    layout: Path  #: the parameter layout the code was generated for, as macros
    seconds: float  #: tracing plus code generation
    operations: Mapping[str, int]  #: elementary operations per function (CasADi's n_instructions)

    @property
    def paths(self) -> List[Path]:
        return [self.source, self.header, self.layout]


def param_names() -> str:
    """The scalar FMI names of :data:`PLATFORM_PARAMETERS` joined by ``';'``: the layout
    of ``params`` that the generated code expects (``plant_core_param_names()``)."""
    return ";".join(scalar_names())


def _layout_header() -> str:
    names = param_names()
    if '"' in names or "\\" in names:
        raise ValueError("a parameter name contains a quote or a backslash")
    return "\n".join([
        f"/* The parameter layout of {GENERATED_NAME}.c: PLATFORM_PARAMETERS flattened row-major.",
        " * Written by stewart_model.codegen; a build artifact, do not edit. */",
        "#ifndef STEWART_PLANT_GEN_LAYOUT_H",
        "#define STEWART_PLANT_GEN_LAYOUT_H",
        f"#define STEWART_GEN_N_PARAMS {N_PARAMS}",
        f'#define STEWART_GEN_PARAM_NAMES "{names}"',
        "#endif",
        "",
    ])


#: put before CasADi's text: its functions keep the full calling convention (iw, w, mem
#: unused here), which -Wextra would report once per function
_PROLOGUE = """/* Generated by stewart_model.codegen from the numpy model (CasADi below); a build artifact. */
#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
"""


def generate(outdir, solver: str = "cholesky", cse: bool = True) -> GeneratedCode:
    """Write the generated C into ``outdir`` and return what was written.

    Parameters
    ----------
    outdir : path
        Folder for ``stewart_plant_gen.c``, ``stewart_plant_gen.h`` and
        ``stewart_plant_gen_layout.h`` (created if needed). Files are rewritten only
        when their text changes, so that compilers and caches keyed on file times or
        contents see an unchanged build as unchanged.
    solver, cse
        See :func:`build_functions`.

    Returns
    -------
    GeneratedCode
    """
    ca = _casadi()
    t0 = time.perf_counter()
    functions = build_functions(solver=solver, cse=cse)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    cg = ca.CodeGenerator(GENERATED_NAME + ".c", {"with_header": True, "casadi_int": "int", "casadi_real": "double",
                                                  "verbose": False})
    for f in functions.values():
        cg.add(f)
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + os.sep)
        texts = {n: (Path(tmp) / n).read_text() for n in (f"{GENERATED_NAME}.c", f"{GENERATED_NAME}.h")}
    texts[f"{GENERATED_NAME}.c"] = _PROLOGUE + texts[f"{GENERATED_NAME}.c"]
    texts[f"{GENERATED_NAME}_layout.h"] = _layout_header()
    for name, text in texts.items():
        path = outdir / name
        if not path.exists() or path.read_text() != text:
            tmp = path.with_name(f"{path.name}.tmp{os.getpid()}")
            tmp.write_text(text)
            tmp.replace(path)
    seconds = time.perf_counter() - t0
    return GeneratedCode(outdir / f"{GENERATED_NAME}.c", outdir / f"{GENERATED_NAME}.h",
                         outdir / f"{GENERATED_NAME}_layout.h", seconds,
                         {n: int(f.n_instructions()) for n, f in functions.items()})


# ---------------------------------------------------------------------- compiled library
#: stem of the compiled library (plant_core.c + the generated C)
LIBRARY_STEM = "stewart_plant_core"
#: plant_core.h's PLANT_CORE_ABI this binding is written for
PLANT_CORE_ABI = 2
#: return codes of plant_core's functions (plant_core.h's PlantCoreStatus)
STATUS = {0: "ok", 1: "diverged", 2: "bad argument", 3: "evaluation failed", 4: "no static equilibrium",
          5: "singular matrix", 6: "out of memory"}
#: rows and columns of the linear mode's W (plant_core.h's PLANT_CORE_W_ROWS, PLANT_CORE_W_COLS)
W_SHAPE = (N_STATE + N_OUTPUT, N_STATE + 42 + 1)


class PlantCoreError(RuntimeError):
    """The compiled plant core cannot be used: missing, built for another parameter
    layout or interface, or it failed; the message says which and what to do."""


class PlantCore:
    """ctypes binding of the compiled plant core (``fmus/native/plant_core.h``).

    Loading checks that the library implements the interface this binding is written
    for and was generated for this package's parameter table (same names, same
    order), so that a stale library is refused rather than fed the wrong numbers.

    Parameters
    ----------
    path : path
        The shared library (``stewart_cosim.build.compile_plant_core``).

    Raises
    ------
    PlantCoreError
        If the library cannot be loaded or does not match.

    Examples
    --------
    The arrays' dtype is float64, C order; ``step`` advances ``X`` and writes ``y``
    in place::

        core = PlantCore(stewart_cosim.build.compile_plant_core("stewart-build/native"))
        X = core.initial_state(np.zeros(6), np.zeros(6))
        y = np.empty(30)
        core.step(X, y, u, params_vector(platform), 5e-4, 1)
    """

    def __init__(self, path):
        import ctypes

        self.path = Path(path)
        try:
            lib = ctypes.CDLL(str(self.path))
        except OSError as e:
            raise PlantCoreError(f"cannot load the compiled plant core {self.path}: {e}") from e
        try:
            abi, nparams, names = lib.plant_core_abi, lib.plant_core_n_params, lib.plant_core_param_names
        except AttributeError as e:
            raise PlantCoreError(f"{self.path} is not a plant core library (no plant_core_* functions): {e}") from e
        abi.restype = nparams.restype = ctypes.c_int
        names.restype = ctypes.c_char_p
        if abi() != PLANT_CORE_ABI:
            raise PlantCoreError(f"{self.path} implements plant_core interface {abi()}, this binding is for "
                                 f"{PLANT_CORE_ABI}; rebuild it (stewart-cosim build)")
        got = names().decode()
        if nparams() != N_PARAMS or got != param_names():
            mine = param_names().split(";")
            theirs = got.split(";")
            first = next((i for i, (a, b) in enumerate(zip(mine, theirs)) if a != b), min(len(mine), len(theirs)))
            raise PlantCoreError(
                f"{self.path} was generated for another parameter table ({len(theirs)} parameters, first difference "
                f"at position {first}: {theirs[first] if first < len(theirs) else 'end'!r} where this package has "
                f"{mine[first] if first < len(mine) else 'end'!r}); regenerate and rebuild it")
        P, D, I = ctypes.c_void_p, ctypes.c_double, ctypes.c_int
        lib.plant_core_step.argtypes = [P, P, P, P, D, I, D]
        lib.plant_core_step.restype = I
        for f in (lib.plant_core_derivative, lib.plant_core_outputs):
            f.argtypes = [P] * 8
            f.restype = I
        lib.plant_core_home_mass_hp.argtypes = [P, P, P]
        lib.plant_core_home_mass_hp.restype = I
        lib.plant_core_initial_state.argtypes = [P, P, P]
        lib.plant_core_initial_state.restype = None
        lib.plant_core_home_decoupling.argtypes = [P, P]
        lib.plant_core_home_decoupling.restype = I
        lib.plant_core_equilibrium.argtypes = [P, P, P]
        lib.plant_core_equilibrium.restype = I
        lib.plant_core_linearize.argtypes = [P] * 9
        lib.plant_core_linearize.restype = I
        lib.plant_core_discretize.argtypes = [P] * 6 + [D, P]
        lib.plant_core_discretize.restype = I
        lib.plant_core_expm.argtypes = [I, P, P]
        lib.plant_core_expm.restype = I
        lib.plant_core_linear_step.argtypes = [P, P, P, D]
        lib.plant_core_linear_step.restype = I
        lib.plant_core_linear_outputs.argtypes = [P] * 6
        lib.plant_core_linear_outputs.restype = None
        self.lib = lib
        #: the raw step function, ``(X, y, u, params: addresses, h, substeps, limit2) -> status``
        self.step_raw = lib.plant_core_step
        #: the raw linear step, ``(W, xin, r: addresses, limit2) -> status`` (plant_core_linear_step)
        self.linear_step_raw = lib.plant_core_linear_step

    @staticmethod
    def _in(a, n, name):
        a = np.ascontiguousarray(a, dtype=float)
        if a.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
        return a

    @staticmethod
    def _out(a, n, name):
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == (n,) and a.flags.c_contiguous
                and a.flags.writeable):
            raise ValueError(f"{name} must be a writeable C-contiguous float64 array of shape ({n},)")
        return a

    def _check(self, status, what):
        if status == 3:
            raise PlantCoreError(f"{what}: a generated function of {self.path} failed")

    def step(self, X, y, u, params, h: float, substeps: int, limit2: float = float("inf")) -> bool:
        """One communication step in place (``plant_core_step``).

        Parameters
        ----------
        X : (12,) float64 ndarray
            State, advanced in place.
        y : (30,) float64 ndarray
            Outputs at the step's end, written in place.
        u : (42,) array_like
            The FMU's inputs: leg force, wrench, base pose, velocity, acceleration, jerk, snap.
        params : (N_PARAMS,) array_like
            :func:`params_vector`.
        h : float
            Communication step [s].
        substeps : int
            RK4 steps (>= 1).
        limit2 : float
            The step is refused if the new position's squared norm is not below it.

        Returns
        -------
        bool
            False if the new state is not finite or beyond ``limit2`` (X and y unchanged).
        """
        X, y = self._out(X, 12, "X"), self._out(y, 30, "y")
        u, params = self._in(u, 42, "u"), self._in(params, N_PARAMS, "params")
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        status = self.step_raw(X.ctypes.data, y.ctypes.data, u.ctypes.data, params.ctypes.data, float(h),
                               int(substeps), float(limit2))
        if status == 2:
            raise ValueError(f"plant_core_step refused h = {h!r}, substeps = {substeps!r}")
        self._check(status, "plant_core_step")
        return status == 0

    def _state_function(self, f, n_out, X, base: BaseMotion, Fa, wrench, params):
        args = [self._in(X, 12, "X"), self._in(base.pose, 6, "base.pose"), self._in(base.velocity, 6, "base.velocity"),
                self._in(base.acceleration, 6, "base.acceleration"), self._in(Fa, 6, "Fa"),
                self._in(wrench, 6, "wrench"), self._in(params, N_PARAMS, "params")]
        out = np.empty(n_out)
        self._check(f(*[a.ctypes.data for a in args], out.ctypes.data), f.__name__)
        return out

    def derivative(self, X, base: BaseMotion, Fa, wrench, params) -> np.ndarray:
        """``Dynamics.derivative`` in C; shape (12,)."""
        return self._state_function(self.lib.plant_core_derivative, N_STATE, X, base, Fa, wrench, params)

    def outputs(self, X, base: BaseMotion, Fa, wrench, params) -> np.ndarray:
        """``Dynamics.outputs`` in C; shape (30,)."""
        return self._state_function(self.lib.plant_core_outputs, N_OUTPUT, X, base, Fa, wrench, params)

    def home_mass_hp(self, params):
        """Mass matrix and ``H_p`` at the home pose, two (6, 6) arrays."""
        p = self._in(params, N_PARAMS, "params")
        M, Hp = np.empty(36), np.empty(36)
        self._check(self.lib.plant_core_home_mass_hp(p.ctypes.data, M.ctypes.data, Hp.ctypes.data),
                    "plant_core_home_mass_hp")
        return M.reshape(6, 6), Hp.reshape(6, 6)

    def initial_state(self, pose, rate) -> np.ndarray:
        """The state from the initial pose and pose rate (the FMU's ``initial.*``); shape (12,)."""
        pose, rate = self._in(pose, 6, "pose"), self._in(rate, 6, "rate")
        X = np.empty(12)
        self.lib.plant_core_initial_state(pose.ctypes.data, rate.ctypes.data, X.ctypes.data)
        return X

    # ------------------------------------------------------------------ the linear mode
    def home_decoupling(self, params) -> np.ndarray:
        """``B = M^-1 H_p`` at home (``plant_core_home_decoupling``), (6, 6).

        Raises
        ------
        numpy.linalg.LinAlgError
            If the mass matrix is singular or not finite.
        """
        p = self._in(params, N_PARAMS, "params")
        B = np.empty(36)
        status = self.lib.plant_core_home_decoupling(p.ctypes.data, B.ctypes.data)
        self._check(status, "plant_core_home_decoupling")
        if status:
            raise np.linalg.LinAlgError("the mass matrix at home is singular or not finite")
        return B.reshape(6, 6)

    def equilibrium(self, params) -> np.ndarray:
        """The static equilibrium state (``plant_core_equilibrium``; :func:`.linearize.equilibrium`).

        Raises
        ------
        RuntimeError
            If Newton's method finds none (the message gives the residual, as numpy's).
        """
        import ctypes

        p = self._in(params, N_PARAMS, "params")
        X = np.empty(12)
        res = ctypes.c_double(0.0)
        status = self.lib.plant_core_equilibrium(p.ctypes.data, X.ctypes.data, ctypes.byref(res))
        self._check(status, "plant_core_equilibrium")
        if status:
            raise RuntimeError(f"no static equilibrium found (residual {res.value:.3g})")
        return X

    def linearize(self, X0, params, u0=None):
        """``LinearModel`` about ``(X0, u0)`` (``plant_core_linearize``; :func:`.linearize.linearize`)."""
        from .linearize import N_INPUT, LinearModel

        X0, p = self._in(X0, 12, "X0"), self._in(params, N_PARAMS, "params")
        u0 = self._in(np.zeros(N_INPUT) if u0 is None else u0, N_INPUT, "u0")
        A, B, C, D = np.empty((12, 12)), np.empty((12, N_INPUT)), np.empty((N_OUTPUT, 12)), np.empty((N_OUTPUT, N_INPUT))
        f0, y0 = np.empty(12), np.empty(N_OUTPUT)
        self._check(self.lib.plant_core_linearize(*[a.ctypes.data for a in (X0, u0, p, A, B, C, D, f0, y0)]),
                    "plant_core_linearize")
        return LinearModel(A, B, C, D, X0.copy(), u0.copy(), f0, y0)

    def discretize(self, lin, h: float) -> np.ndarray:
        """``W`` of ``DiscreteLinearPlant(lin, h)`` (``plant_core_discretize``), shape (42, 55).

        Raises
        ------
        ValueError
            If ``h`` or the model is not finite (the exponential cannot be formed).
        """
        args = [np.ascontiguousarray(a, dtype=float) for a in (lin.A, lin.B, lin.C, lin.D, lin.f0, lin.y0)]
        W = np.empty(W_SHAPE)
        status = self.lib.plant_core_discretize(*[a.ctypes.data for a in args], float(h), W.ctypes.data)
        self._check(status, "plant_core_discretize")
        if status:
            raise ValueError(f"plant_core_discretize: {STATUS.get(status, status)} (h = {h!r})")
        return W

    def expm(self, M) -> np.ndarray:
        """The matrix exponential of a square matrix (``plant_core_expm``: Pade 13, scaling and squaring)."""
        M = np.ascontiguousarray(M, dtype=float)
        if M.ndim != 2 or M.shape[0] != M.shape[1]:
            raise ValueError(f"M must be square, got shape {M.shape}")
        E = np.empty_like(M)
        status = self.lib.plant_core_expm(M.shape[0], M.ctypes.data, E.ctypes.data)
        if status:
            raise ValueError(f"plant_core_expm: {STATUS.get(status, status)}")
        return E

    def linear_outputs(self, lin, dx, u) -> np.ndarray:
        """The linear model's outputs ``(y0 + C dx) + D u`` (``plant_core_linear_outputs``), shape (30,)."""
        from .linearize import N_INPUT

        C, D, y0 = (np.ascontiguousarray(a, dtype=float) for a in (lin.C, lin.D, lin.y0))
        dx, u = self._in(dx, 12, "dx"), self._in(u, N_INPUT, "u")
        y = np.empty(N_OUTPUT)
        self.lib.plant_core_linear_outputs(C.ctypes.data, D.ctypes.data, y0.ctypes.data, dx.ctypes.data,
                                           u.ctypes.data, y.ctypes.data)
        return y


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m stewart_model.codegen OUTDIR``: generate and print a summary."""
    ap = argparse.ArgumentParser(prog="python -m stewart_model.codegen", description=__doc__.split("\n\n")[0])
    ap.add_argument("outdir", type=Path, help="folder for the generated C")
    ap.add_argument("--solver", choices=("cholesky", "casadi"), default="cholesky")
    ap.add_argument("--no-cse", action="store_true", help="skip common-subexpression elimination")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    a = ap.parse_args(argv)
    g = generate(a.outdir, solver=a.solver, cse=not a.no_cse)
    summary = {"files": [str(p) for p in g.paths], "seconds": round(g.seconds, 3),
               "bytes": g.source.stat().st_size, "operations": dict(g.operations)}
    if a.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"wrote {', '.join(summary['files'])} in {summary['seconds']} s ({summary['bytes']} bytes of C)")
        for n, k in g.operations.items():
            print(f"  {n}: {k} operations")
    return 0


if __name__ == "__main__":
    sys.exit(main())
