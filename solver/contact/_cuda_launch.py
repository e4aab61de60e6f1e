"""Launches of the device step's kernels with their arguments prepared once.

numba-cuda prepares every argument of every launch in Python: a device array becomes
5 + 2 ndim C values, read again from the array object at each launch, and each launch
also makes its stream and launch-configuration objects.  A step of the device time loop
makes about 25 launches with about 200 device arrays among their arguments; prepared
anew, they cost the host more than a millisecond a step on a 2-core virtual machine
(``benchmarks/bench_launch_host.py``), which would bound the full ``sawcut-S45`` at about
ten hours however fast the device.  Between two rebuilds a step's launches take the same
arrays, so :class:`Launcher` prepares each launch's arguments once, by numba-cuda's own
conversion, keeps them by the identity of its kernel, grid, block and arrays, and at the
next launch with the same ones converts only its scalars again (numba-cuda's conversion
too) before it calls the driver, as numba-cuda's own launch does.

The first launch of each kernel, grid, block and arrays goes through numba-cuda's normal
path (which compiles, types and checks it); only the later ones take the prepared
arguments, and only where every argument is a scalar or one of numba's device arrays and
the kernel is neither a debug kernel nor one compiled for its launch configuration.  An
entry holds its kernel and weak references to its arrays: an array freed and another one
made at its address is not the same launch.

Under numba's CUDA simulator, and with a numba-cuda other than the releases of
:data:`KNOWN_RELEASES`, the later launches call the kernel through the normal path with
the entry's arrays and the new scalars: a key that took two arrays for one would fail the
simulator's bitwise tests (one by the arrays' shapes does), but the prepared arguments
themselves are launched only on a device, where a test marked ``gpu`` compares them with
the normal path bit for bit.
"""

from __future__ import annotations

import weakref
from collections import OrderedDict

import numpy as np
from numba import config

SIMULATOR = bool(config.ENABLE_CUDASIM)

# the scalars the step's kernels take (an argument of another type is an array; one that
# takes no weak reference, as another numpy scalar, is launched without an entry)
_SCALARS = frozenset({int, float, bool, np.int64, np.int32, np.float64, np.float32,
                      np.bool_})  # fmt: skip


# the numba-cuda releases whose launch (``_Kernel.launch``) the prepared launches repeat
KNOWN_RELEASES = ("0.30.",)


def _driver_launch():
    """numba-cuda's launch through ``cuda.core`` in the releases of
    :data:`KNOWN_RELEASES`: the driver's launch call, its launch configuration, the
    default stream's object; None under the simulator and where numba launches otherwise
    (the built-in ``numba.cuda``, another numba-cuda: their normal path every time)."""
    if SIMULATOR:
        return None
    try:
        import numba_cuda

        if not str(numba_cuda.__version__).startswith(KNOWN_RELEASES):
            return None
        from numba.cuda import dispatcher
        from numba.cuda._compat import CUDA_CORE_GE_1_0
        from numba.cuda.cudadrv import driver

        launch, launch_config = dispatcher.launch, dispatcher.LaunchConfig
        stream = driver._to_core_stream(0)
    except Exception:  # (no numba-cuda, another layout of it, no driver: numba's launch)
        return None
    return launch, launch_config, stream, bool(CUDA_CORE_GE_1_0)


class _Entry:
    __slots__ = ("args", "arrays", "config", "dispatcher", "fast", "kernel", "scalars",
                 "values")  # fmt: skip


class Launcher:
    """``launcher(kernel, grid, block, *args)`` launches ``kernel[grid, block](*args)``,
    with the arguments of a launch seen before prepared already (see the module).

    :attr:`hits` and :attr:`misses` count the launches that found their arguments
    prepared and those that did not; :attr:`prepared` is False where the later launches
    go through numba-cuda's normal path (the simulator, another numba-cuda)."""

    def __init__(self, capacity: int = 4096):
        self._capacity = capacity
        self._entries: OrderedDict = OrderedDict()
        self._driver = _driver_launch()
        self.hits = self.misses = 0

    @property
    def prepared(self) -> bool:
        """Whether the later launches take their prepared arguments (set False: through
        numba-cuda's normal path, the entries' arrays kept)."""
        return self._driver is not None

    @prepared.setter
    def prepared(self, value: bool) -> None:
        self._driver = _driver_launch() if value else None
        self._entries.clear()

    @property
    def prepared_entries(self) -> int:
        """How many kept launches take their prepared arguments."""
        return sum(e.fast for e in self._entries.values())

    def __call__(self, kernel, grid, block, *args) -> None:
        key = (id(kernel), grid, block,
               *[t if (t := type(a)) in _SCALARS else id(a) for a in args])  # fmt: skip
        entry = self._entries.get(key)
        if entry is not None:
            for r in entry.arrays:
                if r() is None:  # (freed: another array may have its address now)
                    break
            else:
                self.hits += 1
                self._entries.move_to_end(key)
                self._again(entry, kernel, grid, block, args)
                return
        self.misses += 1
        kernel[grid, block](*args)  # (numba-cuda's path: compiles, types, checks)
        try:
            self._entries[key] = self._entry(kernel, grid, block, args)
        except TypeError:  # (an argument without weak references: not kept)
            return
        self._entries.move_to_end(key)  # (a dead entry's key made again: the newest)
        if len(self._entries) > self._capacity:
            self._entries.popitem(last=False)

    def _entry(self, kernel, grid, block, args) -> _Entry:
        e = _Entry()
        e.dispatcher = kernel  # (held: its id in the key is then no other kernel's)
        e.args = [None if type(a) in _SCALARS else weakref.ref(a) for a in args]
        # (the scalars' places in the arguments: None; the arrays are the entry's)
        e.arrays = tuple(r for r in e.args if r is not None)
        e.fast = False
        if self._driver is None or not all(
            type(a) in _SCALARS or getattr(a, "__cuda_memory__", False) for a in args
        ):
            # (anything but numba's device arrays, such as a host array or another
            # library's, is copied, synchronised or kept alive by numba at each launch)
            return e
        try:
            compiled = kernel.overloads.get(tuple(kernel.typeof_pyval(a) for a in args))
            if (compiled is None or getattr(compiled, "launch_config_sensitive", False)
                    or getattr(compiled, "debug", False)):  # fmt: skip
                # (a debug kernel's launch also reads back its device exceptions)
                return e
            _, launch_config, stream, new_config = self._driver
            values, scalars = [], []
            for i, (ty, a) in enumerate(zip(compiled.argument_types, args, strict=True)):
                start = len(values)
                compiled._prepare_args(ty, a, stream, [], values)
                if type(a) in _SCALARS:
                    scalars.append((i, start, len(values) - start, ty))
            dims = {"grid": grid, "block": block, "shmem_size": 0}
            flag = "is_cooperative" if new_config else "cooperative_launch"
            e.config = launch_config(**dims, **{flag: compiled.cooperative})
            e.kernel = (compiled, compiled._codelibrary.get_cufunc().kernel)
        except Exception:  # (anything this numba-cuda does otherwise: its normal path)
            return e
        e.values, e.scalars, e.fast = values, scalars, True
        return e

    def _again(self, e: _Entry, kernel, grid, block, args) -> None:
        if not e.fast:
            call = [a if r is None else r() for a, r in zip(args, e.args, strict=True)]
            kernel[grid, block](*call)
            return
        launch, _, stream, _ = self._driver
        compiled, cu_kernel = e.kernel
        values = e.values
        if e.scalars:
            values = list(values)
            for i, start, n, ty in e.scalars:
                new = []
                compiled._prepare_args(ty, args[i], stream, [], new)
                values[start : start + n] = new
        launch(stream, e.config, cu_kernel, *values)
