"""Errors of the excitation signals."""
from __future__ import annotations

__all__ = ["ParameterError"]


class ParameterError(ValueError):
    """A signal parameter is outside its valid range.

    Carries the parameter ``name``, the offending ``value`` and a text saying what
    the valid range is (``valid``), so that the FMU adapter can log all three under
    the FMU's own variable name. Subclasses :class:`ValueError`, so callers can
    catch either.

    Parameters
    ----------
    name : str
        Name of the parameter (the signal class's field name).
    value : object
        The value that was refused.
    valid : str
        The valid range, as a phrase (``"must be finite and > 0"``).
    """

    def __init__(self, name: str, value, valid: str):
        self.name = name
        self.value = value
        self.valid = valid
        super().__init__(f"parameter {name} = {value!r} is invalid: {valid}")
