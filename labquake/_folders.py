"""Output folders of the pipelines: one writer at a time, and nothing replaced unasked.

``folder_lock(out, what)`` holds an exclusive ``flock`` on ``out/.labquake.lock`` for the
whole job: a second ``labquake run`` into the same folder is refused with one line instead
of two writers corrupting one HDF5 file.  (``labquake sweep`` holds the same kind of lock
on its own file, ``.sweep.lock``.)  The lock is the kernel's: it goes away with the
process, so a killed job leaves no stale lock behind (only the empty file, which the next
job takes); a job that ends removes the file.

One run file has a lock of its own, whoever writes it: ``labquake._paths.run_file_lock``,
which :func:`labquake.solver.simulate` and :func:`~labquake.solver.resume` take.

``refuse_outputs(out, names, overwrite)`` refuses to start when the folder holds what the
job would write, unless ``overwrite``; with it, those files are removed first, so that no
figure or catalogue of the earlier run stays beside the new one.
"""

from __future__ import annotations

from pathlib import Path

from ._paths import partial_in_use

__all__ = ["LOCK_NAME", "folder_lock", "refuse_outputs"]

LOCK_NAME = ".labquake.lock"


class folder_lock:
    """Exclusive lock of an output folder (module docstring); a context manager."""

    def __init__(self, out, what: str = "labquake", name: str = LOCK_NAME):
        self.out = Path(out)
        self.path = self.out / name
        self.what = what

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            self.fh = None
            return self
        import os

        while True:
            fh = open(self.path, "a+")  # held for the whole job
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                raise ValueError(
                    f"another {self.what} is writing into {str(self.out)!r}; wait for it to "
                    "end or choose another folder (-o): one writer per folder"
                ) from None
            # the holder before removes the file as it lets go: a lock taken on the file it
            # removed is no lock (a third writer would make a new one); take the new one
            try:
                same = os.stat(self.path).st_ino == os.fstat(fh.fileno()).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self.fh = fh
                return self
            fh.close()

    def __exit__(self, *exc):
        if self.fh is not None:
            import os

            # removed while still held, so that no empty lock file stays behind: the
            # folder's file only if it is still the one held (not another job's new one)
            try:
                if os.stat(self.path).st_ino == os.fstat(self.fh.fileno()).st_ino:
                    self.path.unlink()
            except FileNotFoundError:
                pass
            self.fh.close()  # (closing releases the lock)
        return False


def _run_status(path: Path) -> str:
    try:
        import h5py

        with h5py.File(path, "r") as f:
            status = f.attrs.get("status", "")
            return status.decode() if isinstance(status, bytes) else str(status)
    except OSError:
        return "unreadable"


def refuse_outputs(out, names, overwrite: bool) -> list[Path]:
    """The outputs of an earlier job in ``out`` (``names``: file names or glob patterns);
    refused without ``overwrite`` (``FileExistsError`` saying what is there and how to
    go on), removed with it.  Returns the files removed."""
    out = Path(out)
    if not out.is_dir():
        return []
    # (a temporary file another live writer is writing is not an earlier job's: kept)
    found = sorted({p for name in names for p in out.glob(name)
                    if p.is_file() and not (p.suffix == ".partial" and partial_in_use(p))})
    if not found:
        return []
    if not overwrite:
        listed = ", ".join(p.name for p in found[:6]) + (" ..." if len(found) > 6 else "")
        hint = ""
        run = out / "run.nc"
        if run in found:
            status = _run_status(run)
            hint = f" (run.nc: status {status!r})"
            resumable = status in ("running", "stopped") or status.startswith("failed")
            if resumable and (out / "run.checkpoint.h5").exists():
                hint += f"; `labquake run -o {out} --resume` continues it"
            elif status == "complete" and not all((out / name).exists()
                                                  for name in ("events.csv", "friction.png")):
                # (the job was interrupted after its simulation: the catalogue or the
                # figures, of which friction.png is always drawn, are to make)
                hint += f"; `labquake run -o {out} --resume` catalogues it"
        raise FileExistsError(
            f"{str(out)!r} holds the outputs of an earlier run: {listed}{hint}; pass "
            "--overwrite to replace them, or choose another folder (-o)"
        )
    for p in found:
        p.unlink()
    return found
