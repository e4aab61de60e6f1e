"""Ctrl-C in the console script's long commands (``labquake simulate``, ``labquake run``):
always the end of the command, also while numba compiles.

Python raises ``KeyboardInterrupt`` for SIGINT in whatever Python code runs next.  While
numba compiles or loads a kernel, that code may be one of llvmlite's ctypes callbacks (the
object-cache hooks LLVM calls with the machine code), where an exception is printed as
"Exception ignored on calling ctypes callback function" and dropped; numba then fails on
its own ("RuntimeError: no compiled object yet") with a traceback and exit status 1.

:class:`interrupts` installs a SIGINT handler that raises ``KeyboardInterrupt`` at once,
except while llvmlite's code is on the main thread's stack: there it holds the interrupt
and tries again every :data:`RETRY` seconds, so that it is raised in numba's own Python
code as soon as LLVM hands back (the command then ends as for any Ctrl-C: its one-line
message, exit status 130).  Held for more than :data:`SAY_AFTER` seconds, it says so; a
second Ctrl-C while one is held ends the process at once, with the command's message and
exit status 130.  Standard library only: the console script installs it before anything
heavy is imported.
"""

from __future__ import annotations

import _thread
import os
import signal
import sys
import threading
import time

__all__ = ["RETRY", "SAY_AFTER", "interrupts"]

RETRY = 0.05  # [s] between the tries of a held interrupt
SAY_AFTER = 1.0  # [s] a held interrupt waits before the command says that it waits
_LLVMLITE = f"{os.sep}llvmlite{os.sep}"


def _in_llvmlite(frame) -> bool:
    """Whether llvmlite's code is on the stack that ``frame`` ends (its ctypes callbacks
    run there)."""
    while frame is not None:
        if _LLVMLITE in frame.f_code.co_filename:
            return True
        frame = frame.f_back
    return False


class interrupts:
    """SIGINT as ``KeyboardInterrupt``, never raised inside llvmlite (module docstring); a
    context manager.  ``message()`` is the line a second Ctrl-C prints before it ends the
    process; ``command`` names the command in the line that says an interrupt waits.

    Installed only in the main thread and where SIGINT has Python's default handler (not
    where it is ignored, as in a process started in the background by a shell)."""

    def __init__(self, command: str, message):
        self.command = command
        self.message = message
        self._old = None
        self._held = None  # when the interrupt now held came
        self._said = False
        self._retry = False
        self._closed = False

    def __enter__(self):
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):  # fmt: skip
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, exc_type, exc, tb):
        self._closed = True
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None
        if exc_type is None and self._held is not None:  # the command ended while it waited
            raise KeyboardInterrupt
        return False

    def _handler(self, signum, frame):
        retry, self._retry = self._retry, False
        if not _in_llvmlite(frame):
            self._held = None
            raise KeyboardInterrupt
        now = time.monotonic()
        if self._held is None:
            self._held = now
        elif not retry:  # pressed again while the first one waits: at once
            self._exit_now()
        elif not self._said and now - self._held > SAY_AFTER:
            self._said = True
            print(f"labquake {self.command}: Ctrl-C: stopping as soon as numba's compiler "
                  "hands back (Ctrl-C again to stop at once)", file=sys.stderr,
                  flush=True)  # fmt: skip
        timer = threading.Timer(RETRY, self._again)
        timer.daemon = True
        timer.start()

    def _again(self):
        if self._closed:
            return
        self._retry = True
        if hasattr(signal, "pthread_kill"):  # a signal: it also ends a sleep or a wait
            signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
        else:
            _thread.interrupt_main(signal.SIGINT)

    def _exit_now(self):
        try:
            line = self.message()
        except Exception:  # (the message must not stop the exit)
            line = f"labquake {self.command}: interrupted"
        try:
            sys.stderr.write(line + "\n")
            sys.stderr.flush()
        finally:
            os._exit(130)
