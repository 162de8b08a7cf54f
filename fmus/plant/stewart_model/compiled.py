"""Finding the compiled library an FMU carries in its ``resources/``, shared by the plant
(``stewart_plant_core``) and the controller (``stewart_ladrc_core``).

Each library is loaded and checked once per process; a library that cannot be used is
remembered as such, and the FMU runs its numpy path and says why.
"""
from __future__ import annotations

import os
from typing import Any, Callable, Dict, Optional, Sequence, Tuple, Type

__all__ = ["find_compiled", "library_files"]


def library_files(stem: str) -> Tuple[str, ...]:
    """The file names a library ``stem`` may have (``.so``, ``.dylib``, ``.dll``), in the order tried."""
    return tuple(stem + ext for ext in (".so", ".dylib", ".dll"))


def find_compiled(resources: Optional[str], hook, files: Sequence[str], load: Callable[[str], Any],
                  error: Type[Exception], cache: Dict[str, Any], what: str, hook_name: str,
                  label: str = "") -> Tuple[Any, str]:
    """The compiled library to use, and a sentence for the FMU's log saying which path runs.

    Parameters
    ----------
    resources : str or None
        The FMU's resources folder.
    hook : None, False or path
        ``None``: look for ``files`` in ``resources``; ``False``: never use one (numpy);
        a path: use that library.
    files : sequence of str
        The file names to look for, in order.
    load : callable
        ``load(path)`` -> the loaded library; raises ``error`` if it cannot be used.
    error : exception type
    cache : dict
        ``{path: library or error}`` of this process.
    what : str
        What it is, for the log (``"compiled plant core"``).
    hook_name : str
        The hook's name, for the log (``"StewartPlatform.PLANT_CORE_LIBRARY"``).
    label : str
        Put before the path in the log (``"plant core "``).

    Returns
    -------
    library or None
        None: the numpy path.
    why : str
    """
    if hook is False:
        return None, f"numpy ({hook_name} is False)"
    if hook is not None:
        path = os.fspath(hook)
    else:
        found = [os.path.join(resources, f) for f in files if resources]
        found = [f for f in found if os.path.isfile(f)]
        if not found:
            return None, f"numpy: no {what} ({files[0]}) in the FMU's resources {resources!r}"
        path = found[0]
    lib = cache.get(path)
    if lib is None:
        try:
            lib = load(path)
        except error as e:
            lib = e
        cache[path] = lib
    if isinstance(lib, error):
        return None, f"numpy: the {what} is unusable ({lib})"
    return lib, f"compiled C: {label}{path}"
