"""Output paths checked before any work, with the standard library only.

Every command refuses an output it could not write before it imports numba, ObsPy or
xarray, and creates nothing while checking: these are the checks its parser-side code
shares (``labquake/cli.py``, ``catalog/_cli_families.py``, ``stats/_cli.py``,
``solver/tools/cli.py``).
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

__all__ = ["check_output_file", "mkdir_error"]


def mkdir_error(folder: Path) -> OSError | None:
    """The error ``folder.mkdir(parents=True, exist_ok=True)`` would raise, told from its
    nearest existing ancestor without creating anything; ``None`` where it would not."""
    missing, p = None, Path(folder)
    while not p.exists() and p != p.parent:  # (exists() is False below a file, too)
        missing, p = p, p.parent
    if not p.is_dir():
        code = errno.EEXIST if missing is None else errno.ENOTDIR
        return OSError(code, os.strerror(code), str(folder))
    if missing is not None and not os.access(p, os.W_OK | os.X_OK):
        return OSError(errno.EACCES, os.strerror(errno.EACCES), str(missing))
    return None


def check_output_file(path: Path, option: str = "-o") -> None:
    """A file to be written into an existing, writable folder (the writers make none)."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{option} {str(path)!r} is a folder; expected a file path")
    folder = path.parent
    if not folder.exists():
        raise ValueError(f"{option} {str(path)!r}: the folder {str(folder)!r} does not exist")
    if not folder.is_dir():
        raise ValueError(f"{option} {str(path)!r}: {str(folder)!r} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {str(path)!r}: the folder {str(folder)!r} is not writable")
