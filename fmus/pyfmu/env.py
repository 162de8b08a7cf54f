"""Make the packages a Python FMU needs importable in the host's interpreter, or say why not.

The FMI layer (``pyfmu_fmi2.c``) runs a Python FMU in the interpreter of the process
that loads it: a Python host's own (fmpy in some virtual environment), else the one
``resources/pyfmu.cfg`` records. Before it imports the slave it calls
:func:`prepare` (this file ships as ``resources/pyfmu_env.py``):

- every package of ``resources/requirements.txt`` importable: nothing to do;
- some missing, and the host runs the Python version the FMU was built with: the
  build's site-packages (``python.site`` in ``pyfmu.cfg``) go to the end of
  ``sys.path``, so that what the host has keeps precedence and only what it lacks
  comes from the build's environment;
- still missing, or another Python version: ``ImportError`` with what is missing,
  which interpreter this is, and the ways out. ``fmi2Instantiate`` then fails with
  that message.

Standard library only, any Python 3.8 or newer.
"""
import importlib.util
import os
import re
import sys

__all__ = ["prepare"]


def _read_cfg(path):
    values = {}
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if line and not line.startswith("#") and "=" in line:
                key, _, value = line.partition("=")
                values[key.strip()] = value.strip()
    return values


def _requirements(path):
    """Import names of the requirements (``numpy>=1.24`` -> ``numpy``)."""
    names = []
    if os.path.isfile(path):
        with open(path, encoding="utf-8") as f:
            for line in f:
                m = re.match(r"\s*([A-Za-z0-9_.\-]+)", line.split("#")[0])
                if m:
                    names.append((m.group(1), m.group(1).replace("-", "_").lower()))
    return names


def _missing(requirements):
    return [req for req, module in requirements if importlib.util.find_spec(module) is None]


def prepare(resources):
    """See the module docstring. ``resources``: the FMU's extracted ``resources`` folder."""
    requirements = _requirements(os.path.join(resources, "requirements.txt"))
    missing = _missing(requirements)
    if not missing:
        return
    cfg = _read_cfg(os.path.join(resources, "pyfmu.cfg"))
    built = cfg.get("python.version", "")
    here = "%d.%d" % sys.version_info[:2]
    site = [p for p in cfg.get("python.site", "").split(os.pathsep) if p]
    if built == here and site:
        for p in site:
            if os.path.isdir(p) and p not in sys.path:
                sys.path.append(p)
        importlib.invalidate_caches()
        missing = _missing(requirements)
        if not missing:
            return
    why = ("the build's packages (%s) do not have them either" % os.pathsep.join(site) if built == here and site
           else "this FMU was built with Python %s, and this is Python %s, so the build's packages (%s) cannot "
                "be used here" % (built or "?", here, os.pathsep.join(site) or "not recorded"))
    raise ImportError(
        "this Python FMU needs %s, which the host's Python (%s) cannot import; %s. Ways out: install them "
        "into that Python (`%s -m pip install -r %s`), or run the FMU's native twin, which needs no Python "
        "(`stewart-cosim build` writes StewartPlatformNative.fmu, LADRCNative.fmu and BaseExcitationNative.fmu "
        "next to it)" % (", ".join(missing), sys.executable, why, sys.executable,
                         os.path.join(resources, "requirements.txt")))
