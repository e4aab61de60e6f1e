"""Output paths checked before any work, with the standard library only.

Every command refuses an output it could not write before it imports numba, ObsPy or
xarray, and creates nothing while checking: these are the checks its parser-side code
shares (``labquake/cli.py``, ``catalog/_cli_families.py``, ``stats/_cli.py``,
``solver/tools/cli.py``), and the output option they all spell ``-o/--out``.

``run_file_lock(path, what)``: one writer per run file, whoever writes it (``labquake
simulate -o RUN.nc``, ``labquake simulate --resume RUN.nc``, the run of ``labquake run`` or
of a sweep: :func:`labquake.solver.simulate` and :func:`~labquake.solver.resume` take it).
It holds an exclusive ``flock`` on ``RUN.nc.lock`` beside the file, which holds the
writer's pid for the message a second writer gets and is removed when the writer ends; the
kernel releases the lock with its process, so the lock file a killed writer leaves is
taken over, with a warning naming that pid.  (``labquake/_folders.py`` locks the output
folders of the pipelines the same way.)

``check_output_file(path, overwrite=..., inputs=...)``: an existing file is replaced only
when asked (``--overwrite``), never when it is one of the command's inputs, and never by a
catalogue when it is an HDF5 (run or checkpoint) file.  ``replacing(path)`` writes a file
whole under a name of its own (:func:`partial_path`) and renames it onto ``path``: a
reader never sees half a file, a killed writer leaves the old one, and two writers of one
path never share a temporary file.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import re
import secrets
from pathlib import Path

__all__ = ["add_out_option", "check_output_file", "mkdir_error", "partial_in_use",
           "partial_path", "put_in_place", "replacing", "run_file_lock"]  # fmt: skip

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def add_out_option(parser, dest: str, alias: str | None = None, **kwargs):
    """A command's output option, ``-o/--out`` (every command spells it so), storing into
    ``dest`` (the attribute the command reads).  ``alias``, an older long spelling
    (``--output``, ``--outdir``), is accepted as well but left out of the help and the
    usage, which show ``-o/--out`` only.  Returns the argparse action."""
    names = ["-o", "--out"] + ([alias] if alias else [])
    action = parser.add_argument(*names, dest=dest, **kwargs)
    # (the parser looks every spelling up in its own table, filled by add_argument; the
    # action's list is what the help, the usage and the error messages show)
    action.option_strings = ["-o", "--out"]
    return action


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


def check_output_file(path: Path, option: str = "-o", overwrite: bool | None = None,
                      inputs=(), what: str = "catalogue") -> None:  # fmt: skip
    """A file to be written into an existing, writable folder (the writers make none).

    With ``overwrite`` given (a command's ``--overwrite``), an existing file is refused
    unless it is True; a file among ``inputs`` is always refused, and so is an HDF5 file
    (a run file, a checkpoint) where ``what`` (a catalogue, figures) would replace it.
    """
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
    if not path.exists():
        return
    for given in inputs:
        if given is not None and Path(given).exists() and os.path.samefile(given, path):
            raise ValueError(f"{option} {str(path)!r} is the input {str(given)!r}: the {what} "
                             "would replace what it is made from; write it elsewhere")  # fmt: skip
    if _is_hdf5(path):
        raise ValueError(f"{option} {str(path)!r} is an HDF5 file (a run file or a "
                         f"checkpoint): a {what} never replaces one; choose another "
                         "name")  # fmt: skip
    if overwrite is False:
        raise FileExistsError(f"{option} {str(path)!r} exists ({path.stat().st_size} bytes); "
                              "pass --overwrite to replace it, or choose another name")  # fmt: skip


def refuse_hdf5(path, who: str, what: str = "a catalogue") -> None:
    """``FileExistsError`` where ``path`` is an HDF5 file (a run file, a checkpoint) that
    ``who``, writing ``what``, would replace: overwrite=True is consent to replace a file
    of the kind written, not a simulation's."""
    path = Path(path)
    if path.is_file() and _is_hdf5(path):
        raise FileExistsError(f"{who}: {str(path)!r} is an HDF5 file (a run file or a "
                              f"checkpoint): {what} never replaces one; choose another "
                              "name")  # fmt: skip


def _is_hdf5(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            return fh.read(len(HDF5_SIGNATURE)) == HDF5_SIGNATURE
    except OSError:
        return False


def partial_path(path) -> Path:
    """The name a writer writes ``path`` under before the rename onto it: beside it,
    ``NAME.<pid>-<8 hex digits>.partial``, its own (a second writer of ``path`` gets
    another), with the suffix ``.partial`` that the outputs' cleanups look for."""
    path = Path(path)
    return path.with_name(f"{path.name}.{os.getpid()}-{secrets.token_hex(4)}.partial")


_PARTIAL = re.compile(r"\.(\d+)-[0-9a-f]{8}\.partial$")


def partial_in_use(path) -> bool:
    """Whether the temporary file ``path`` (``NAME.<pid>-<hex>.partial``,
    :func:`partial_path`) may still be written: its writer's process is alive on this
    machine (or may be: another user's).  A cleanup removes only the others, a killed
    writer's; a name without a pid (``NAME.partial``) is an old killed writer's."""
    m = _PARTIAL.search(Path(path).name)
    if m is None:
        return False
    pid = int(m.group(1))
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (OSError, OverflowError):  # (another user's process, or no signals here)
        return True
    return True


@contextlib.contextmanager
def replacing(path, exclusive: bool = False):
    """``with replacing(path) as tmp:`` write ``tmp`` whole; it is renamed onto ``path``
    when the block ends, removed if the block raises (the old ``path`` kept either way).
    ``exclusive``: see :func:`put_in_place`."""
    tmp = partial_path(path)
    try:
        yield tmp
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    put_in_place(tmp, path, exclusive)


def put_in_place(tmp, path, exclusive: bool = False) -> None:
    """Rename the finished temporary file ``tmp`` onto ``path``.

    ``exclusive`` (a command without ``--overwrite``, which checked that ``path`` was free
    when it started): ``path`` is never replaced, even by a file another writer put there
    since (a hard link is made, which fails where a file exists); the new file is then
    kept beside it as ``STEM.<pid>SUFFIX`` and a ``FileExistsError`` says where."""
    tmp, path = Path(tmp), Path(path)
    if not exclusive:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)
        tmp.unlink()
        return
    except FileExistsError:
        pass
    except OSError:  # (a file system without hard links: a check, with its window)
        if not path.exists():
            os.replace(tmp, path)
            return
    kept = path.with_name(f"{path.stem}.{os.getpid()}-{secrets.token_hex(2)}{path.suffix}")
    os.replace(tmp, kept)
    raise FileExistsError(
        f"{str(path)!r} appeared while this was being written (another writer?) and is "
        f"left as it is; this output is kept as {str(kept)!r}"
    )


class run_file_lock:
    """Exclusive lock of one run file (module docstring); a context manager.  A second
    writer gets a ``ValueError`` naming the file and the holder's pid."""

    def __init__(self, run_file, what: str = "labquake simulate"):
        self.run_file = Path(run_file)
        # beside the file itself: a link to it, or another spelling of its path, takes the
        # same lock
        real = Path(os.path.realpath(self.run_file))
        self.path = real.with_name(real.name + ".lock")
        self.what = what
        self.fd = None

    def check(self) -> None:
        """Refuse (as :meth:`__enter__` would) where another writer holds the lock now;
        takes nothing and creates nothing (the command line asks before its imports)."""
        try:
            import fcntl

            fd = os.open(self.path, os.O_RDWR)
        except (ImportError, OSError):  # no lock file (or no locks): nobody holds it
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise self._busy(_read_pid(fd)) from None
        finally:
            os.close(fd)  # (releases what it took)

    def _busy(self, holder) -> ValueError:
        return ValueError(
            f"{str(self.run_file)!r} is being written by another process (pid "
            f"{holder or 'unknown'}, lock {str(self.path)!r}); wait for it to end or write "
            "another file: one writer per run file"
        )

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            return self
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise ValueError(f"cannot lock {str(self.run_file)!r} for writing: {exc}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = _read_pid(fd)
                os.close(fd)
                raise self._busy(holder) from None
            # the holder before us removes the file as it ends: locked a removed file?
            try:
                current = os.stat(self.path)
            except FileNotFoundError:
                current = None
            mine = os.fstat(fd)
            if current is not None and os.path.samestat(current, mine):
                break
            os.close(fd)
        left = _read_pid(fd)
        if left and left != os.getpid():
            logging.getLogger("labquake").warning(
                "%s: taking over the lock %r that pid %s left (it no longer holds it: killed "
                "or crashed)", self.what, str(self.path), left)  # fmt: skip
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            try:
                self.path.unlink()  # (removed while still held: see __enter__)
            except OSError:
                pass
            os.close(self.fd)  # (closing releases the lock)
            self.fd = None
        return False


def _read_pid(fd) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        return int(text) if text else None
    except (OSError, ValueError):
        return None
