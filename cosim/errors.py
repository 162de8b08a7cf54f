"""Typed exceptions of the co-simulation master.

Every exception derives from :class:`CosimError` (a :class:`RuntimeError`) and,
where the cause is bad input rather than a failed computation, also from
:class:`ValueError`, so callers can catch either the project's base class or the
built-in they already expect (the style of python-control's
``ControlDimension(ValueError)``). Each carries the context a user needs to act:
the component, the variable, the FMI function, the simulated time, the FMU's log.

An error raised from a running simulation keeps what was recorded up to that point
in :attr:`CosimError.result` (a structured array with a ``time`` field, or ``None``
when nothing was recorded), so a failure at t = 9.9 s does not throw away 9.9 s of
results.
"""
from __future__ import annotations

import difflib
import re
from typing import List, Optional, Sequence

__all__ = [
    "CosimError",
    "FMICallError",
    "ConnectionCheckError",
    "SSPError",
    "ParameterBindingError",
    "UnknownVariableError",
    "UnknownParameterSetError",
    "STATUS_NAMES",
    "close_matches",
]

#: an FMU's log line refusing a communication step that is not a multiple of its period, e.g. "... is not a
#: whole multiple of the controller's sample period sample_period = 0.0005 s": group 1 is the period
_MULTIPLE_OF = re.compile(r"not an? (?:whole |integer )?multiple of\b[^0-9]*?([0-9]+(?:\.[0-9]*)?(?:[eE][-+]?[0-9]+)?)"
                          r"\s*s\b")

#: FMI 2.0 status codes (fmi2Status) and their names
STATUS_NAMES = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal", 5: "fmi2Pending"}


class CosimError(RuntimeError):
    """Base class of all errors raised by :mod:`cosim`.

    Parameters
    ----------
    message : str
        Human-readable description, naming what failed and what to do.
    result : numpy.ndarray or None, optional
        Results recorded before the error (structured array with a ``time`` field).

    Attributes
    ----------
    result : numpy.ndarray or None
        The partial result, attached by the master when the error ends a run.
    """

    def __init__(self, message: str, *, result=None):
        super().__init__(message)
        self.result = result


class FMICallError(CosimError):
    """An FMI function returned fmi2Discard, fmi2Error or fmi2Fatal.

    Parameters
    ----------
    component : str
        Name of the component (FMU instance) in the system.
    function : str
        The FMI function, e.g. ``"fmi2DoStep"``.
    status : int
        The fmi2Status returned (2 discard, 3 error, 4 fatal).
    time : float or None
        Simulated time at which the call was made [s] (for ``fmi2DoStep`` the
        start of the failed step).
    log : sequence of str, optional
        The FMU's log lines collected through the logger callback, oldest first.
    step_index : int or None, optional
        Index k of the communication point t_k at which the call was made.
    result : numpy.ndarray or None, optional
        Results recorded before the failure.

    Notes
    -----
    The project's FMUs (the FMI layer in ``fmus/pyfmu``) map a Python exception
    raised inside a slave to ``fmi2Error`` (``fmi2Fatal`` if it asks for it) and a
    ``do_step`` returning ``False`` to ``fmi2Discard``, with the message in the log.
    pythonfmu's own binary maps every exception to ``fmi2Fatal`` and forwards
    messages only with ``loggingOn=fmi2True`` (the master always sets it).
    """

    def __init__(
        self,
        component: str,
        function: str,
        status: int,
        time: Optional[float],
        log: Sequence[str] = (),
        *,
        step_index: Optional[int] = None,
        result=None,
    ):
        self.component = component
        self.function = function
        self.status = int(status)
        self.time = time
        self.log = list(log)
        self.step_index = step_index
        super().__init__(self._compose(), result=result)

    @property
    def status_name(self) -> str:
        """Name of the returned status, e.g. ``"fmi2Fatal"`` (``"fmi3Fatal"`` for an FMI 3.0 function)."""
        name = STATUS_NAMES.get(self.status, f"illegal status {self.status}")
        if self.function.startswith("fmi3") and name.startswith("fmi2"):
            name = "fmi3" + name[4:]
        return name

    #: the last sentence of the message, for callers in Python (a command line says where it wrote them)
    RESULT_HINT = "Results recorded so far are in the exception's .result."

    def describe(self, result_hint: bool = True) -> str:
        """The message; without its last sentence about :attr:`result` for ``result_hint=False``."""
        return self._compose(result_hint)

    def _compose(self, result_hint: bool = True) -> str:
        when = "before the first step" if self.time is None else f"at t = {self.time!r} s"
        if self.step_index is not None and self.time is not None:
            when += f" (communication point k = {self.step_index})"
        lines = [f"{self.function} of component {self.component!r} returned {self.status_name} {when}."]
        if self.log:
            lines.append("FMU log (last lines):")
            lines.extend(f"  {line}" for line in self.log[-20:])
        else:
            lines.append("The FMU logged nothing.")
        lines.append("What to do: " + self._advice() + (" " + self.RESULT_HINT if result_hint else ""))
        return "\n".join(lines)

    def refused_step_multiple(self) -> Optional[str]:
        """The period [s] the FMU's log asks the communication step to be a whole multiple of, as written there
        (``"0.0005"``), or ``None``: a sampled-data FMU refusing the step it was given."""
        if not self.function.endswith("DoStep"):
            return None
        for line in reversed(self.log):
            m = _MULTIPLE_OF.search(line)
            if m:
                return m.group(1)
        return None

    def _advice(self) -> str:
        function = "fmi2" + self.function[4:] if self.function.startswith("fmi3") else self.function
        period = self.refused_step_multiple()
        if period is not None:
            what = (f"The FMU refused the communication step: it needs a step that is a whole multiple of "
                    f"{period} s (its sample period). Run the master at such a step (--step, step_size), e.g. "
                    f"{period} s, or change the FMU's sample period; a smaller step does not help unless it "
                    "is such a multiple.")
        elif function in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2SetupExperiment"):
            what = ("The FMU refused its start values or parameters in initialization: check the values "
                    "named in the log against their valid ranges (parameter sets, start_values, --set).")
        elif function.startswith("fmi2Set"):
            what = "The FMU refused a value it was given: check the variable's type and range."
        elif self.status == 2:
            what = ("The FMU discarded the step (e.g. a non-finite input or a diverging state): check the "
                    "inputs and parameters near this time, or try a smaller step size.")
        elif self.status == 4 and any("run out of process)" in line for line in self.log):
            what = ("The FMU's own process ended or hung (the log above says how, and in which call); the "
                    "master and the other components were not affected. To see where it fails, run that "
                    "component in process under a debugger (gdb --args python ...), or report it with the "
                    "call and time above to the FMU's vendor.")
        elif self.status == 4:
            what = ("The FMU failed fatally (the reason is in the log above); the instance gets no further "
                    "FMI calls but fmi2FreeInstance.")
        else:
            what = "The FMU reported an error; see its log above."
        return what


class ConnectionCheckError(CosimError, ValueError):
    """The system's connections are inconsistent (causality, type, unit, sources).

    Parameters
    ----------
    problems : sequence of str
        Every problem found, one readable sentence each (all are reported, not only
        the first).
    """

    def __init__(self, problems: Sequence[str], *, result=None):
        self.problems = list(problems)
        head = f"{len(self.problems)} connection problem(s) in the system:"
        super().__init__("\n".join([head] + [f"  - {p}" for p in self.problems]), result=result)


class SSPError(CosimError, ValueError):
    """An SSP file (``.ssp``, ``.ssd``, ``.ssv``) is malformed or uses an unsupported feature.

    Parameters
    ----------
    message : str
        What is wrong.
    file : str or None, optional
        The file (path, or member name inside an ``.ssp`` archive).
    element : str or None, optional
        The XML element concerned, e.g. ``"ssd:Connection"``.
    line : int or None, optional
        Source line of the element.
    """

    def __init__(self, message: str, *, file: Optional[str] = None, element: Optional[str] = None,
                 line: Optional[int] = None, result=None):
        self.file = file
        self.element = element
        self.line = line
        where = []
        if file:
            where.append(str(file))
        if line:
            where.append(f"line {line}")
        if element:
            where.append(f"<{element}>")
        prefix = (", ".join(where) + ": ") if where else ""
        super().__init__(prefix + message, result=result)


class ParameterBindingError(CosimError, ValueError):
    """A start value or parameter cannot be applied to a component.

    Parameters
    ----------
    message : str
        What is wrong and what to do.
    component : str or None, optional
        The component the value was meant for.
    variable : str or None, optional
        The variable name as given.
    close_matches : sequence of str, optional
        Similar existing names (difflib), shown in the message.
    """

    def __init__(self, message: str, *, component: Optional[str] = None, variable: Optional[str] = None,
                 close_matches: Sequence[str] = (), result=None):
        self.component = component
        self.variable = variable
        self.close_matches = list(close_matches)
        if self.close_matches:
            message += " Did you mean: " + ", ".join(repr(m) for m in self.close_matches) + "?"
        super().__init__(message, result=result)


class UnknownVariableError(CosimError, LookupError):
    """A variable name (to record, get or set) does not exist in the system.

    Parameters
    ----------
    name : str
        The name as given (``"component.variable"``).
    close_matches : sequence of str, optional
        Similar existing names (difflib), shown in the message.
    reason : str, optional
        Replaces the default explanation.
    """

    def __init__(self, name: str, close_matches: Sequence[str] = (), reason: Optional[str] = None, *, result=None):
        self.name = name
        self.close_matches = list(close_matches)
        message = reason or f"{name!r} is not a variable of the system (names are 'component.variable')."
        if self.close_matches:
            message += " Did you mean: " + ", ".join(repr(m) for m in self.close_matches) + "?"
        super().__init__(message, result=result)

    def __str__(self) -> str:  # LookupError would quote the message like a KeyError
        return self.args[0]


class UnknownParameterSetError(SSPError, LookupError):
    """A parameter set asked for by name (``--parameter-set NAME``) is not in the package.

    Not a malformed package: the name is wrong. A :class:`SSPError` still, so callers
    that catch those keep working.

    Parameters
    ----------
    name : str
        The name as given.
    available : sequence of str
        The names of the package's parameter sets (each once, in the order given).
    file : str, optional
        The package.
    """

    def __init__(self, name: str, available: Sequence[str], *, file: Optional[str] = None, result=None):
        self.name = name
        self.available = list(dict.fromkeys(available))
        self.close_matches = close_matches(name, self.available, n=3)
        message = (f"no parameter set named {name!r}; the package's parameter sets are "
                   f"{', '.join(self.available) or 'none'} (or give an .ssv file).")
        if self.close_matches:
            message += " Did you mean: " + ", ".join(repr(m) for m in self.close_matches) + "?"
        super().__init__(message, file=file, result=result)

    def __str__(self) -> str:  # LookupError would quote the message like a KeyError
        return self.args[0]


def close_matches(name: str, candidates, n: int = 5) -> List[str]:
    """Up to ``n`` names similar to ``name`` (difflib), best first: the "did you mean" of error messages."""
    return difflib.get_close_matches(name, list(candidates), n=n, cutoff=0.5)
