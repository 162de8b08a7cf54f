"""The compiled LADRC law (``fmus/native/ladrc_core.c``) behind :class:`MimoLADRC`'s interface.

The numpy law in :mod:`.law` is the readable reference. Its matrix products run in
the process's BLAS, whose kernel (and so the last bits of every product) depends on
the CPU and on the environment (``OPENBLAS_CORETYPE``, the thread count). The C law
computes the same equations in loops with a fixed order of operations, so it gives
the same doubles in every host and process; the LADRC FMU steps in it when its
``resources/`` carry the library (``stewart_ladrc_core.so``, compiled by the build
from ``ladrc_core.c`` and the plant core, whose ``plant_core_home_decoupling`` gives
``B = M^-1 H_p`` without LAPACK). The C law and the numpy law agree to 1e-12 of each
signal (``tests/unit/test_ladrc_core.py``); the C law and the native FMU
``LADRCNative`` are the same code and agree bit for bit.

This module imports nothing of FMI and needs only numpy and ctypes.
"""
from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Optional

import numpy as np

from stewart_model.compiled import find_compiled, library_files
from stewart_model.params import ParameterError

from .law import LADRCParams, N_CHANNELS

__all__ = ["LIBRARY_STEM", "LADRCCoreError", "LADRCLibrary", "CompiledLADRC", "find_library", "STATUS",
           "STEP_SIZE_ERROR"]

#: stem of the compiled library in an FMU's resources (ladrc_core.c + plant_core.c + the generated plant C)
LIBRARY_STEM = "stewart_ladrc_core"
#: ladrc_core.h's LADRC_STATE_SIZE and LADRC_MSG_SIZE
STATE_SIZE = 42
MSG_SIZE = 2048
#: ladrc_core.h's return codes
STATUS = {0: "ok", 1: "bad parameter", 2: "bad B", 3: "bad initial input", 4: "not ready",
          10: "step size", 11: "input not finite", 12: "retune out of range", 13: "diverged"}
#: a communication step that is not a whole multiple of the sample period (fmi2Error)
STEP_SIZE_ERROR = 10
#: first code of a refused step (fmi2Discard): the law is unchanged
DISCARD = 11

_LIBRARIES = {}  # path -> LADRCLibrary or LADRCCoreError: each library is loaded and checked once per process


class LADRCCoreError(RuntimeError):
    """The compiled LADRC law cannot be used (missing, or not the interface this binding
    is written for), or refused a call; the message says which."""


class LADRCLibrary:
    """ctypes binding of a library with ``ladrc_core.h``'s functions.

    Parameters
    ----------
    path : path
        The shared library.

    Raises
    ------
    LADRCCoreError
        If it cannot be loaded or lacks the functions.
    """

    def __init__(self, path):
        self.path = Path(path)
        try:
            lib = ctypes.CDLL(str(self.path))
        except OSError as e:
            raise LADRCCoreError(f"cannot load the compiled LADRC law {self.path}: {e}") from e
        P, D, I, S, C = ctypes.c_void_p, ctypes.c_double, ctypes.c_int, ctypes.c_size_t, ctypes.c_char_p
        try:
            lib.ladrc_size.restype = S
            lib.ladrc_size.argtypes = []
            lib.ladrc_configure.argtypes = [P, D, D, D, D, D, D, C, C, I, P, P, S]
            lib.ladrc_initialize.argtypes = [P, P, P, P, P, P, P, P, P, S]
            lib.ladrc_set_tuning.argtypes = [P, D, D, D, D, D]
            lib.ladrc_set_tuning.restype = None
            lib.ladrc_retune.argtypes = [P, D, D, D, D, D, P, S]
            lib.ladrc_step.argtypes = [P, D, D, P, P, P, P, P, P, P, P, S]
            lib.ladrc_get_state.argtypes = [P, P]
            lib.ladrc_get_state.restype = None
            lib.ladrc_set_state.argtypes = [P, P]
            for f in (lib.ladrc_configure, lib.ladrc_initialize, lib.ladrc_retune, lib.ladrc_step,
                      lib.ladrc_set_state):
                f.restype = I
        except AttributeError as e:
            raise LADRCCoreError(f"{self.path} is not a LADRC law library (no ladrc_* functions): {e}") from e
        self.lib = lib
        self.size = int(lib.ladrc_size())
        #: the raw step, ``(core, t, h, y, r, u, u_cmd, z1, z2, z3, msg, msg_size) -> status``
        self.step_raw = lib.ladrc_step


def find_library(resources: Optional[str], hook=None):
    """The compiled law in an FMU's ``resources`` folder, and a sentence saying which law runs.

    Parameters
    ----------
    resources : str or None
        The FMU's resources folder.
    hook : None, False or path
        ``None``: look in ``resources``; ``False``: never use one (numpy); a path:
        use that library.

    Returns
    -------
    library : LADRCLibrary or None
        None: the numpy law.
    why : str
        For the FMU's log.
    """
    return find_compiled(resources, hook, library_files(LIBRARY_STEM), LADRCLibrary, LADRCCoreError, _LIBRARIES,
                         "compiled law", "LADRC.LADRC_CORE_LIBRARY")


class CompiledLADRC:
    """:class:`~stewart_ladrc.law.MimoLADRC`'s interface over the C law.

    Parameters
    ----------
    library : LADRCLibrary
    params : LADRCParams
    B : (6, 6) array_like
        The decoupling matrix (validated again by the C law).
    active : bool
        False: zero force and command, the observer does not run (the FMU's ``active``).

    Raises
    ------
    LADRCCoreError
        If the C law refuses the parameters or B (its message is the Python adapter's).

    Notes
    -----
    The outputs ``u``, ``u_cmd`` and ``z`` are views of one (5, 6) buffer, rows u,
    u_cmd, z1, z2, z3, written by every call that changes them (:attr:`outputs`).
    """

    STATE_SIZE = STATE_SIZE

    def __init__(self, library: LADRCLibrary, params: LADRCParams, B, active: bool = True):
        self._library = library
        self._lib = library.lib
        # the struct as opaque memory aligned for double
        self._core = np.zeros((library.size + 7) // 8, dtype=np.float64)
        self._c = self._core.ctypes.data
        self._msg = ctypes.create_string_buffer(MSG_SIZE)
        self._out = np.zeros((5, N_CHANNELS))
        base, row = self._out.ctypes.data, N_CHANNELS * self._out.itemsize
        self._out_ptrs = tuple(base + k * row for k in range(5))
        self._state = np.zeros(STATE_SIZE)
        self._B = np.ascontiguousarray(B, dtype=np.float64).reshape(N_CHANNELS, N_CHANNELS).copy()
        self.active = bool(active)
        self._configure(params)

    # ----------------------------------------------------------------- configuration
    def _text(self) -> str:
        return self._msg.value.decode("utf-8", "replace")

    def _refused(self, status, what):
        if status:
            raise LADRCCoreError(f"{what}: {self._text() or STATUS.get(status, status)}")

    def _configure(self, params: LADRCParams):
        p = params
        status = self._lib.ladrc_configure(self._c, p.omega_o, p.omega_c, p.xi, p.b0, p.u_max, p.h,
                                           p.observer.encode(), p.gains.encode(), int(self.active),
                                           self._B.ctypes.data, self._msg, MSG_SIZE)
        self._refused(status, "ladrc_configure")
        self.params = p
        self._initialized = False
        self.last_status = 0

    def set_params(self, params: LADRCParams) -> None:
        """Change the tuning now (``ladrc_retune``); the state is kept. A change of ``h``,
        the observer or the gains reconfigures the law and keeps the state."""
        if not isinstance(params, LADRCParams):
            raise TypeError(f"params must be LADRCParams, not {type(params).__name__}")
        old = self.params
        if (params.h, params.observer, params.gains) != (old.h, old.observer, old.gains):
            state = self.get_state() if self._initialized else None
            self._configure(params)
            if state is not None:
                self.set_state(state)
            return
        status = self._lib.ladrc_retune(self._c, params.omega_o, params.omega_c, params.xi, params.b0, params.u_max,
                                        self._msg, MSG_SIZE)
        self._refused(status, "ladrc_retune")
        self.params = params

    def set_tuning(self, omega_o, omega_c, xi, b0, u_max) -> None:
        """Record a tuning for the next :meth:`fmu_step`, which validates and applies it (``ladrc_set_tuning``)."""
        self._lib.ladrc_set_tuning(self._c, float(omega_o), float(omega_c), float(xi), float(b0), float(u_max))

    # ----------------------------------------------------------------- running
    def initialize(self, y0, r):
        """Start from ``y0`` (``ladrc_initialize``); returns ``u``.

        Raises
        ------
        ParameterError
            If ``y0`` or ``r`` is not six numbers.
        LADRCCoreError
            If one is not finite (the message names it as the FMU does).
        """
        y0 = np.ascontiguousarray(y0, dtype=np.float64)
        r = np.ascontiguousarray(r, dtype=np.float64)
        if y0.shape != (N_CHANNELS,) or r.shape != (N_CHANNELS,):
            raise ParameterError("y0" if y0.shape != (N_CHANNELS,) else "r", None, "must be six finite numbers")
        status = self._lib.ladrc_initialize(self._c, y0.ctypes.data, r.ctypes.data, *self._out_ptrs, self._msg,
                                            MSG_SIZE)
        self._refused(status, "ladrc_initialize")
        self._initialized = True
        return self.u

    def fmu_step(self, t: float, h: float, y_address: int, r_address: int, out_address: int) -> Optional[str]:
        """One doStep of the FMU adapter in C (``ladrc_step``): the step-size, input,
        retune and divergence checks, then the law; the outputs u, u_cmd, z1, z2, z3 (30
        consecutive doubles) at ``out_address``. ``h`` may be any whole multiple of the
        sample period (that many samples, the inputs held). Returns None, or the refusal's
        message (then nothing has changed); :attr:`last_status` is its code
        (:data:`STEP_SIZE_ERROR` for a step that is no multiple of the period)."""
        o = out_address
        status = self._library.step_raw(self._c, t, h, y_address, r_address, o, o + 48, o + 96, o + 144, o + 192,
                                        self._msg, MSG_SIZE)
        self.last_status = status
        if status:
            return self._text()
        return None

    def step(self, y, r):
        """Fold ``y`` and the force last applied into the observer; return the next force.

        Raises
        ------
        LADRCCoreError
            If the C law refuses the step (a non-finite input, or the state would diverge).
        """
        y = np.ascontiguousarray(y, dtype=np.float64)
        r = np.ascontiguousarray(r, dtype=np.float64)
        status = self._library.step_raw(self._c, 0.0, self.params.h, y.ctypes.data, r.ctypes.data, *self._out_ptrs,
                                        self._msg, MSG_SIZE)
        self._refused(status, "ladrc_step")
        return self.u

    # ----------------------------------------------------------------- outputs
    @property
    def outputs(self) -> np.ndarray:
        """(5, 6): u, u_cmd, z1, z2, z3 as the last call wrote them (u, u_cmd zero when inactive)."""
        return self._out

    @property
    def u(self) -> np.ndarray:
        return self._out[0]

    @property
    def u_cmd(self) -> np.ndarray:
        return self._out[1]

    @property
    def z(self) -> np.ndarray:
        return self._out[2:]

    # ----------------------------------------------------------------- state
    def get_state(self) -> list:
        """The dynamic state as :meth:`MimoLADRC.get_state` lays it out (42 floats)."""
        self._lib.ladrc_get_state(self._c, self._state.ctypes.data)
        return self._state.tolist()

    def set_state(self, state) -> None:
        """Restore a state of :meth:`get_state` (or of ``MimoLADRC.get_state``), bit-exactly."""
        a = np.ascontiguousarray(state, dtype=np.float64)
        if a.shape != (STATE_SIZE,):
            raise ParameterError("state", f"<{a.size} values>", f"must be a list of {STATE_SIZE} floats from get_state()")
        self._refused(self._lib.ladrc_set_state(self._c, a.ctypes.data), "ladrc_set_state")
        self._initialized = True
        # the outputs as the FMU publishes them after a restore
        s = a.reshape(7, N_CHANNELS)
        self._out[2:] = s[:3]
        self._out[0] = s[6] if self.active else 0.0
        self._out[1] = s[5] if self.active else 0.0
