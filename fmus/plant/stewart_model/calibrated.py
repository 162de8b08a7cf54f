"""Loader of the shipped, calibrated parameter set (``data/calibrated.json``).

The file is written by ``fmus/plant/calibrate.py``; it holds the platform
parameters, the calibration targets and what the calibration achieved.
"""
from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

from .params import Platform

DATA_FILE = Path(__file__).with_name("data") / "calibrated.json"

__all__ = ["DATA_FILE", "load_calibrated", "calibration_record"]


@lru_cache(maxsize=1)
def calibration_record() -> dict:
    """The whole JSON record (parameters, targets, achieved values, provenance)."""
    with open(DATA_FILE, encoding="utf-8") as f:
        return json.load(f)


def load_calibrated() -> Platform:
    """The calibrated :class:`Platform`."""
    return Platform.from_dict(calibration_record()["platform"])
