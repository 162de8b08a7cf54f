"""Physics of the Stewart isolation platform: plain numpy, no FMI.

Modules: :mod:`.params` (frozen parameter objects), :mod:`.rotations` (attitude
convention), :mod:`.kinematics` (eqs. 1-5), :mod:`.dynamics` (eqs. 6-15, corrected),
:mod:`.integrate` (fixed-step integration with the Taylor base hold),
:mod:`.linearize` (A, B, C, D about any pose; exact discretisation).
"""
from .params import Geometry, Legs, ParameterError, Payload, Platform
from .dynamics import BaseMotion, Dynamics

__all__ = ["Geometry", "Legs", "ParameterError", "Payload", "Platform", "BaseMotion", "Dynamics"]
