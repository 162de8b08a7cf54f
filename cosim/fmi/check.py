"""Checks of one FMU file: FMPy's validation, and a binary for this platform."""
from __future__ import annotations

import platform
import sys
import zipfile
from pathlib import Path
from typing import List

__all__ = ["check_fmu", "platform_dir"]


def platform_dir() -> str:
    """The FMI 2.0 name of this platform's binaries folder (``linux64``, ``win64``, ``darwin64``)."""
    bits = "64" if sys.maxsize > 2**32 else "32"
    return {"linux": "linux", "win32": "win", "darwin": "darwin"}.get(sys.platform, sys.platform) + bits


def check_fmu(path: Path | str) -> List[str]:
    """Problems with an FMU: what ``fmpy.validation.validate_fmu`` reports, and a missing
    binary for this platform (empty list if clean)."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    problems = list(validate_fmu(str(path)))
    try:
        md = read_model_description(str(path))
        ext = {"linux": ".so", "win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")
        kind = md.coSimulation or md.modelExchange
        if md.fmiVersion.startswith("3."):  # FMI 3.0 names the folder by a platform tuple (x86_64-linux)
            from fmpy import platform_tuple as arch
        else:
            arch = platform_dir()
        binary = f"binaries/{arch}/{kind.modelIdentifier}{ext}"
        with zipfile.ZipFile(path) as z:
            if binary not in z.namelist():
                problems.append(f"{path}: no binary {binary} for this platform ({platform.platform()})")
    except Exception as e:  # an unreadable FMU is reported by validate_fmu already
        problems.append(f"{path}: {e}")
    return problems
