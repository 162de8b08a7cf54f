"""Access to an SSP package: an ``.ssp`` archive, an unpacked folder or a bare ``.ssd``."""
from __future__ import annotations

import contextlib
import os
import posixpath
import struct
import zipfile
import zlib
from pathlib import Path
from typing import List, Optional, Union
from urllib.parse import unquote


from cosim.errors import SSPError
from cosim.ssp.model import ParameterBinding
from cosim.ssp.names import DEFAULT_SSD


_ZIP_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, ValueError, struct.error)


# --------------------------------------------------------------------------- package access
class SSPPackage:
    """An SSP package: an ``.ssp`` (zip) archive or an unpacked folder.

    Parameters
    ----------
    path : str or os.PathLike
        ``.ssp`` file, folder holding ``SystemStructure.ssd``, or a ``.ssd`` file
        (its folder is then the package and its name the SSD to read).

    Attributes
    ----------
    path : pathlib.Path
        The archive or folder.
    is_archive : bool
        True for a zip archive.
    ssd_name : str
        The SSD to read by default (``SystemStructure.ssd`` unless a ``.ssd`` file was given).
    """

    def __init__(self, path: Union[str, os.PathLike]):
        p = Path(path)
        self.ssd_name = DEFAULT_SSD
        if p.is_file() and p.suffix.lower() == ".ssd":
            self.ssd_name = p.name
            p = p.parent
        if not p.exists():
            raise SSPError("no such SSP file or folder", file=str(p))
        self.path = p
        self.is_archive = p.is_file()
        if self.is_archive and not zipfile.is_zipfile(p):
            raise SSPError("not a zip archive (an .ssp must be a zip file)", file=str(p))

    def __repr__(self) -> str:
        return f"SSPPackage({str(self.path)!r})"

    def describe(self, member: str) -> str:
        """``"archive.ssp!member"`` or the file path, for messages."""
        return f"{self.path}!{member}" if self.is_archive else str(self.path / member)

    def _member(self, member: str) -> str:
        try:
            return _normalize_member(member)
        except SSPError as e:
            raise SSPError(str(e), file=str(self.path)) from None

    def members(self) -> List[str]:
        """Every file in the package, as posix paths relative to its root."""
        if self.is_archive:
            with self._zip() as zf:
                return [n for n in zf.namelist() if not n.endswith("/")]
        return sorted(f.relative_to(self.path).as_posix() for f in self.path.rglob("*") if f.is_file())

    def variants(self) -> List[str]:
        """The system structures of the package: every ``.ssd`` at its root, ``SystemStructure.ssd``
        (the default) first. An ``.ssp`` may hold several variants of a system (SSP 1.0, 7.3)."""
        ssds = sorted(m for m in self.members() if "/" not in m and m.lower().endswith(".ssd"))
        return sorted(ssds, key=lambda m: m != DEFAULT_SSD)

    def variant(self, name: str) -> str:
        """The ``.ssd`` member a variant name means (``native`` or ``native.ssd``).

        Raises
        ------
        SSPError
            If the package has no such SSD; the message lists those it has.
        """
        have = self.variants()
        for candidate in (name, f"{name}.ssd"):
            if candidate in have:
                return candidate
        raise SSPError(f"the package has no variant {name!r}; it has "
                       + ", ".join(f"{Path(m).stem} ({m})" for m in have), file=str(self.path))

    def exists(self, member: str) -> bool:
        """True if the package holds that file."""
        member = self._member(member)
        if self.is_archive:
            with self._zip() as zf:
                try:
                    return not zf.getinfo(member).is_dir()
                except KeyError:
                    return False
        return (self.path / member).is_file()

    def read_bytes(self, member: str) -> bytes:
        """The content of a file of the package."""
        member = self._member(member)
        try:
            if self.is_archive:
                with self._zip() as zf:
                    return zf.read(member)
            return (self.path / member).read_bytes()
        except (KeyError, FileNotFoundError, IsADirectoryError):
            raise SSPError(f"the package has no file {member!r}", file=str(self.path)) from None
        except _ZIP_ERRORS as e:  # damaged or exotic archive
            raise SSPError(f"cannot read {member!r} from the archive ({type(e).__name__}: {e}); the .ssp is damaged "
                           "or uses a feature zipfile cannot read: pack it again", file=str(self.path)) from None

    @contextlib.contextmanager
    def _zip(self):
        """The archive opened, a damaged one refused with an SSPError naming it."""
        try:
            zf = zipfile.ZipFile(self.path)
        except _ZIP_ERRORS as e:
            raise SSPError(f"not a readable zip archive ({type(e).__name__}: {e}); pack it again",
                           file=str(self.path)) from None
        with zf:
            yield zf

    def local_path(self, member: str, scratch_dir: Union[str, os.PathLike]) -> Path:
        """A filesystem path to a member: the file itself for folders, else extracted into ``scratch_dir``."""
        member = self._member(member)
        if not self.is_archive:
            p = self.path / member
            if not p.is_file():
                raise SSPError(f"the package has no file {member!r}", file=str(self.path))
            return p
        target = Path(scratch_dir) / member
        if not target.is_file():
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(self.read_bytes(member))
        return target


def _normalize_member(member: str) -> str:
    """Resolve a relative URI/path inside the package to a posix member name."""
    if member.startswith("file:"):
        raise SSPError(f"absolute URI {member!r} is not a member of the package")
    m = posixpath.normpath(unquote(member).replace("\\", "/"))
    if m.startswith("../") or m == ".." or m.startswith("/"):
        raise SSPError(f"{member!r} points outside the package (SSP allows relative URIs inside it only)")
    return m[2:] if m.startswith("./") else m


def _binding_member(binding: ParameterBinding, component_source: Optional[str]) -> str:
    """The package member a binding's ``source`` refers to (honouring ``sourceBase``)."""
    if binding.source_base == "component" and component_source is not None:
        return _normalize_member(posixpath.join(posixpath.dirname(component_source), binding.source))
    return _normalize_member(binding.source)
