"""Progress lines of the run drivers: how often, off a terminal; the line a run starts
with (its steps and projected wall time) and the one that says numba is compiling.

Only the standard library at the top (``labquake sweep`` projects its campaign with it
before the solver is imported); :func:`compilation_notice` imports numba when it opens.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys

__all__ = [
    "COST_BASIS",
    "COST_PER_GRAIN_STEP",
    "LOG_INTERVAL_ENV",
    "LONG_RUN",
    "compilation_notice",
    "estimated_grains",
    "format_duration",
    "log_interval",
    "long_run",
    "projection",
    "say",
]

log = logging.getLogger("labquake.solver")

# [s] of wall time per grain and step of a fault run, for the projection a run starts with:
# the demo's (570 grains, finite elements and stations included) in docs/performance.md,
# 161 000 steps in 144 s on one thread of the 2-core EPYC, warm numba cache
COST_PER_GRAIN_STEP = 1.57e-6
COST_BASIS = ("at 1.6 us per grain and step, the demo's speed on one thread in "
              "docs/performance.md")  # fmt: skip
# [s] of projected wall time above which the start line says the run is long
LONG_RUN = 3600.0

# environment variable that overrides the drivers' own intervals (a batch job's log, a test
# through the console script): seconds of wall time, >= 0
LOG_INTERVAL_ENV = "LABQUAKE_LOG_INTERVAL"


def log_interval(default: float) -> float:
    """[s] of wall time between progress lines off a terminal: ``$LABQUAKE_LOG_INTERVAL``
    where it is set, else ``default``.

    Raises ``ValueError`` on a value that is not a finite number of seconds >= 0.
    """
    value = os.environ.get(LOG_INTERVAL_ENV, "").strip()
    if not value:
        return float(default)
    try:
        seconds = float(value)
    except ValueError:
        seconds = math.nan
    if not (math.isfinite(seconds) and seconds >= 0):
        raise ValueError(f"{LOG_INTERVAL_ENV}={value!r}: expected a number of seconds >= 0 "
                         "(wall time between progress lines off a terminal)")  # fmt: skip
    return seconds


def say(message: str) -> None:
    """A line of the run drivers that is not a progress line: through the
    ``labquake.solver`` logger where it shows INFO (logging set up so, or the drivers' own
    stderr handler off a terminal), else on stderr (a terminal, beside its bar)."""
    if log.isEnabledFor(logging.INFO):
        log.info("%s", message)
    else:
        print(message, file=sys.stderr, flush=True)


def format_duration(seconds: float) -> str:
    """``42 s``, ``3.5 min``, ``2.1 h``, ``12 days``."""
    if not math.isfinite(seconds):
        return "forever"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.0f} days"


def projection(name: str, steps: float, grains: float, dt: float, t_end: float,
               t_now: float = 0.0) -> str:  # fmt: skip
    """The line a run starts with: its steps (``(t_end - t_now) / dt``) and the wall time
    ``steps x grains x COST_PER_GRAIN_STEP`` they take, said plainly when that is over
    :data:`LONG_RUN`."""
    seconds = steps * grains * COST_PER_GRAIN_STEP
    span = f"t = {t_now:.4g} to " if t_now > 0 else ""
    line = (f"{name}: {steps:,.0f} steps of {dt:.3g} s ({span}t_end = {t_end:.4g} s), "
            f"{grains:,.0f} grains: about {format_duration(seconds)} of wall time "
            f"({COST_BASIS})")  # fmt: skip
    return line + long_run(seconds, f"t_end = {t_end:.4g} s")


def long_run(seconds: float, what: str) -> str:
    """What a start line adds to a projection over :data:`LONG_RUN` (``what``: the setting
    that made it long)."""
    if seconds <= LONG_RUN:
        return ""
    return (f"; that is more than {LONG_RUN / 3600:g} h: if {what} is not what you meant, "
            "stop it (Ctrl-C) and change it")  # fmt: skip


def estimated_grains(scene) -> float:
    """About how many grains a scene's model has, from its keys alone (before it is
    built): one grain per d² in the two grain layers along the fault of a fault scene, in
    the sample of a triaxial one (within 2 % of the built demo, ``sawcut-S45``, ``shear``
    and ``triaxial-small``)."""
    d = scene.grain_size
    if scene.kind == "sawcut":
        theta = math.radians(scene.fault_angle_deg)
        band = scene.width / math.cos(theta) - scene.layer_thickness * math.tan(theta) - d
        return max(2.0 * band * scene.layer_thickness / d**2, 1.0)
    if scene.kind == "shear":
        return 2.0 * scene.length * scene.layer_thickness / d**2
    return scene.width * scene.height / d**2


@contextlib.contextmanager
def on_first_compile(callback):
    """While open, ``callback()`` once, when numba first compiles a kernel (a kernel
    without cached machine code; a cached one is loaded without an event).  Nothing with a
    numba that has no event API."""
    try:
        from numba.core import event
    except ImportError:
        yield
        return

    class FirstCompile(event.Listener):
        said = False

        def on_start(self, ev):
            if not self.said:
                self.said = True
                callback()

        def on_end(self, ev):
            pass

    listener = FirstCompile()
    event.register("numba:compile", listener)
    try:
        yield
    finally:
        event.unregister("numba:compile", listener)


@contextlib.contextmanager
def compilation_notice(name: str, enabled: bool = True):
    """While open, the first kernel that numba compiles (the first run after an install or
    a change of the kernels) is said in one line through :func:`say`.  ``enabled=False``
    (``-q``): nothing."""
    if not enabled:
        yield
        return
    with on_first_compile(lambda: say(
        f"{name}: numba is compiling the solver's kernels (they are not in its cache: the "
        "first run after an install or a change of them); this takes a few minutes, once"
    )):  # fmt: skip
        yield
