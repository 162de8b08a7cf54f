"""Describe this Python interpreter for the FMI layer of our Python FMUs (``pyfmu_fmi2.c``).

Run as ``python -I probe.py``; prints ``key = value`` lines:

``python.executable``
    the interpreter (a venv's ``bin/python`` stays as it is: the embedded
    interpreter finds the venv from it, as ``python`` itself does);
``python.libpython``
    the shared libpython the FMU loads into a process that has no Python
    (empty when this Python has none: it is then usable from Python hosts only);
``python.version``
    ``major.minor``;
``python.site``
    its site-packages folders, joined by ``os.pathsep`` (a Python host of the same
    version that lacks a package the FMU needs takes it from there: ``env.py``).

``stewart-cosim build`` runs it with the building interpreter and writes the lines
into each FMU's ``resources/pyfmu.cfg``; the FMU itself runs it (shipped as
``resources/pyfmu_probe.py``) with the interpreter named by ``STEWART_COSIM_PYTHON``.
Standard library only, any Python 3.8 or newer.
"""
import os
import sys
import sysconfig


def libpython():
    """Path of this interpreter's shared libpython, or '' if it has none."""
    names = [sysconfig.get_config_var(k) for k in ("INSTSONAME", "LDLIBRARY")]
    names = [n for n in names if n and not n.endswith(".a")]
    dirs = [sysconfig.get_config_var(k) for k in ("LIBDIR", "LIBPL")]
    multiarch = sysconfig.get_config_var("MULTIARCH")
    if multiarch:
        dirs += ["/usr/lib/" + multiarch, "/lib/" + multiarch]
    dirs += [os.path.join(sys.base_prefix, "lib"), "/usr/lib", "/usr/lib64"]
    for name in names:
        for d in dirs:
            if d:
                p = os.path.join(d, name)
                if os.path.isfile(p):
                    return os.path.realpath(p)
    return ""


def main():
    print("python.executable = " + os.path.abspath(sys.executable))
    print("python.libpython = " + libpython())
    print("python.version = %d.%d" % sys.version_info[:2])
    paths = sysconfig.get_paths()
    site = []
    for key in ("purelib", "platlib"):
        p = os.path.abspath(paths[key])
        if p not in site and os.path.isdir(p):
            site.append(p)
    print("python.site = " + os.pathsep.join(site))


if __name__ == "__main__":
    main()
