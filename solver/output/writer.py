"""Streaming run-file writer: the file grows in place, block by block, and stays readable.

The run file (CONTRACT.md) is opened once with h5netcdf; the root ``time`` dimension, the
``history`` group's ``time`` and the ``grains`` group's ``snapshot`` are unlimited.  Each
``append_*`` resizes and writes a block of rows; :meth:`RunWriter.flush` flushes **the
underlying h5py file** (h5netcdf's own ``flush`` does not reach HDF5: a process killed
after it left an unreadable file) and updates the ``status`` attribute.  Memory does not
grow with the length of a run: the caller buffers a block, this writes it and forgets it.
"""

from __future__ import annotations

from pathlib import Path

import h5netcdf
import h5py
import numpy as np

__all__ = ["RunFileDamaged", "RunWriter"]

FAULT_VARIABLES = {
    "slip_rate": ("m/s", "fault-parallel slip rate (upper minus lower side)"),
    "slip": ("m", "cumulative fault slip (displacement jump across the fault)"),
    "shear_stress": ("Pa", "shear stress sigma_nt on the fault (Eq. 5, lower frontier)"),
    "normal_stress": ("Pa", "normal stress sigma_nn on the fault, compression positive (Eq. 4)"),
}


def check_attrs(attrs: dict) -> None:
    """Refuse, before a file is opened, a root attribute the run file cannot hold: a
    string with a NUL or not UTF-8, or a value that is not a bool, an integer within
    int64, a float or a string (an array of them).  Found after the file was opened, it
    would leave a truncated file in place of the one it replaces."""
    for key, value in attrs.items():
        if isinstance(value, str):
            ok = "\x00" not in value
            try:
                value.encode("utf-8")
            except UnicodeEncodeError:
                ok = False
        else:
            try:
                ok = np.asarray(value).dtype.kind in "biuf"
            except (OverflowError, ValueError, TypeError):
                ok = False
        if not ok:
            raise ValueError(f"run file attribute {key!r} is {value!r}; expected a bool, an "
                             "integer within int64, a float or UTF-8 text without NUL "
                             "characters")  # fmt: skip


class RunFileDamaged(ValueError):
    """A stopped run file lacks rows its checkpoint relies on: it cannot be resumed."""


class RunWriter:
    """Append-only writer of a labquake run file.

    Parameters
    ----------
    path : str or os.PathLike
        The run file; created (an existing file is replaced: the caller decides).
    x : ndarray of shape (n_stations,) or None
        Station positions along the fault [m]; None: a run without a fault (the triaxial
        test's), whose root group holds its attributes only.
    attrs : dict
        Root attributes (CONTRACT.md), written at once.
    history : dict
        ``name -> (units, long_name)`` of the history group's variables.
    n_grains : int
        Grains of the ``grains`` snapshots (0: no such group).
    grain_area : ndarray of shape (n_grains,), optional
    chunk_rows : int
        Rows per HDF5 chunk along the unlimited dimensions.
    compression : str or None
        None (the default), ``"gzip"`` (level 1) or ``"lzf"``: the filter of the ``grains``
        snapshots' variables, one chunk per snapshot, written once (a process killed while
        it writes one can leave that snapshot unreadable, not the earlier ones).  The
        variables that grow by rows (fault, history, interface) are never compressed: each
        append rewrites their last, partial chunk, and a process killed in the middle of
        rewriting a compressed chunk leaves it unreadable ("filter returned failure during
        read"), rows flushed before included; an uncompressed chunk is rewritten in place
        with the same bytes for those rows, so a kill loses only the rows after the last
        :meth:`flush`.
    compress_rows : bool
        Compress the row-appended variables with ``compression`` too: a file that is not
        kill-safe, for a writer that is never killed (``benchmarks/bench_output.py``
        measures what it saves).
    """

    @classmethod
    def reopen(cls, path, history, rows: dict) -> RunWriter:
        """Reopen a run file to append, cut back to ``rows`` (the row counts of a
        checkpoint: whatever a killed run flushed after it is dropped).

        A process killed in the middle of a write may leave the file's metadata half
        updated (HDF5 is not journalled).  So every appended variable is checked against
        ``rows`` before anything changes: one shorter than its checkpoint (rows the
        checkpoint relies on are lost) is a :class:`RunFileDamaged` naming it, and the file is
        left as it was.  Each variable is then attached to its dimension and cut back to
        its rows one by one, not through the dimension's list of its variables, which a
        kill can leave without one of them.
        """
        self = cls.__new__(cls)
        self.path = Path(path)
        self._history = dict(history)
        self.rows = {k: int(v) for k, v in rows.items()}
        with h5py.File(self.path, "r") as h5:  # checked before it is opened to write
            self._layout(h5)
            self.n_grains = h5["grains"]["grain"].shape[0] if "grains" in h5 else 0
            for key, (group, dim, names) in self._appended.items():
                for name in (dim, *names):
                    where = f"{group}/{name}".lstrip("/")
                    if name not in h5[group or "/"]:
                        raise ValueError(f"run file {str(self.path)!r} has no variable "
                                         f"{where!r}: not the file its checkpoint was written "
                                         "beside")  # fmt: skip
                    held = h5[group or "/"][name].shape[0]
                    if held < self.rows[key]:
                        raise RunFileDamaged(
                            f"run file {str(self.path)!r}: {where!r} holds {held} rows, its "
                            f"checkpoint {self.rows[key]}: rows the checkpoint relies on are "
                            "lost (the stopped run was killed in the middle of a write); "
                            "simulate the run again from t = 0"
                        )
        self._file = h5netcdf.File(self.path, "a")
        h5 = self._file._h5file
        for key, (group, dim, names) in self._appended.items():
            scale = h5[group or "/"][dim]
            for name in names:
                ds = h5[group or "/"][name]
                if not h5py.h5ds.is_attached(ds.id, scale.id, 0):
                    ds.dims[0].attach_scale(scale)
            self._resize(key, self.rows[key])
        self.flush("running")
        return self

    def _layout(self, h5):
        """``self._appended``: rows key -> (group, unlimited dimension, its variables other
        than the dimension's own), the variables each ``append_*`` grows (``h5``: the file,
        open in h5py)."""
        self._appended = {"history": ("history", "time", list(self._history))}
        if "x" in h5:  # (a run without a fault, the triaxial test's, has no root rows)
            self._appended["fault"] = ("", "time", list(FAULT_VARIABLES))
        if "grains" in h5:
            names = ["snapshot_time", "x", "y", "damage"]
            names += [n for n in ("vertex_x", "vertex_y") if n in h5["grains"]]
            self._appended["grains"] = ("grains", "snapshot", names)
        if "interface" in h5:
            names = ["snapshot_time", "damage_profile", "shear_rate_profile", "axial_strain",
                     "mean_slip"]  # fmt: skip
            self._appended["interface"] = ("interface", "snapshot", names)

    def _resize(self, key, size):
        """Every variable of an unlimited dimension to ``size`` rows, each one itself."""
        group, dim, names = self._appended[key]
        h5 = self._file._h5file[group or "/"]
        (self._file[group] if group else self._file).resize_dimension(dim, size)
        for name in names:
            if h5[name].shape[0] != size:
                h5[name].resize(size, axis=0)

    def __init__(self, path, x, attrs, history, n_grains=0, grain_area=None, chunk_rows=256,
                 compression=None, z=None, grain_vertex_ptr=None, compress_rows=False):  # fmt: skip
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        opts = {}
        if compression == "gzip":
            opts = {"compression": "gzip", "compression_opts": 1, "shuffle": True}
        elif compression == "lzf":
            opts = {"compression": "lzf", "shuffle": True}
        elif compression is not None:
            raise ValueError(f"compression is {compression!r}; expected 'gzip', 'lzf' or None")
        rows_opts = opts if compress_rows else {}
        check_attrs(attrs)
        try:
            self._file = h5netcdf.File(self.path, "w")
        except OSError as exc:
            if "already open" not in str(exc):
                raise
            raise OSError(
                f"cannot replace {str(self.path)!r}: this process holds it open (an xarray "
                "Dataset or h5py File of it not closed: close it, or write the run elsewhere)"
            ) from None
        f = self._file
        if x is not None:
            n = int(np.asarray(x).size)
            f.dimensions = {"time": None, "x": n}
            self._coord(f, "time", ("time",), "s", "time since the start of the run",
                        chunk_rows)  # fmt: skip
            xv = f.create_variable("x", ("x",), float)
            xv[:] = np.asarray(x, float)
            xv.attrs.update(units="m", long_name="along-fault position of the station")
            for name, (units, long_name) in FAULT_VARIABLES.items():
                v = f.create_variable(name, ("time", "x"), float,
                                      chunks=(chunk_rows, max(n, 1)), **rows_opts)  # fmt: skip
                v.attrs.update(units=units, long_name=long_name)
        for key, value in attrs.items():
            f.attrs[key] = value
        h = f.create_group("history")
        h.dimensions = {"time": None}
        self._coord(h, "time", ("time",), "s", "time since the start of the run", chunk_rows)
        self._history = dict(history)
        for name, (units, long_name) in self._history.items():
            v = h.create_variable(name, ("time",), float, chunks=(chunk_rows,), **rows_opts)
            v.attrs.update(units=units, long_name=long_name)
        self.n_grains = int(n_grains)
        if self.n_grains:
            g = f.create_group("grains")
            g.dimensions = {"snapshot": None, "grain": self.n_grains}
            self._coord(g, "snapshot_time", ("snapshot",), "s", "time of the snapshot", 16)
            for name, units, long_name in (("x", "m", "grain centroid x"),
                                           ("y", "m", "grain centroid y"),
                                           ("damage", "1", "grain relative damage")):  # fmt: skip
                v = g.create_variable(name, ("snapshot", "grain"), float,
                                      chunks=(1, self.n_grains), **opts)  # fmt: skip
                # CF: snapshot_time is the snapshots' coordinate
                v.attrs.update(units=units, long_name=long_name, coordinates="snapshot_time")
            if grain_area is not None:
                a = g.create_variable("area", ("grain",), float)
                a[:] = np.asarray(grain_area, float)
                a.attrs.update(units="m2", long_name="grain area")
            if grain_vertex_ptr is not None:
                # polygons: the vertices of grain i are vertex_x/y[:, ptr[i]:ptr[i + 1]]
                ptr = np.asarray(grain_vertex_ptr, np.int64)
                g.dimensions["vertex"] = int(ptr[-1])
                g.dimensions["grain_plus_one"] = ptr.size
                pv = g.create_variable("vertex_offset", ("grain_plus_one",), np.int64)
                pv[:] = ptr
                pv.attrs.update(units="1", long_name="first polygon vertex of each grain "
                                "(CSR offsets into the vertex dimension)")  # fmt: skip
                for name in ("vertex_x", "vertex_y"):
                    v = g.create_variable(name, ("snapshot", "vertex"), float,
                                          chunks=(1, int(ptr[-1])), **opts)  # fmt: skip
                    v.attrs.update(units="m", long_name=f"grain polygon vertex {name[-1]}",
                                   coordinates="snapshot_time")  # fmt: skip
        self.z = None
        if z is not None:
            self.z = np.asarray(z, float)
            i = f.create_group("interface")
            i.dimensions = {"snapshot": None, "z": self.z.size}
            self._coord(i, "snapshot_time", ("snapshot",), "s", "time of the snapshot", 16)
            zv = i.create_variable("z", ("z",), float)
            zv[:] = self.z
            zv.attrs.update(units="m", long_name="fault-normal position, 0 at the fault plane")
            for name, dims, units, long_name in (
                ("damage_profile", ("snapshot", "z"), "1", "along-fault averaged relative damage"),
                ("shear_rate_profile", ("snapshot", "z"), "1/s",
                 "shear rate of the grains' fault-parallel velocity averaged since the "
                 "previous snapshot"),
                ("axial_strain", ("snapshot",), "1", "axial strain at the snapshot"),
                ("mean_slip", ("snapshot",), "m", "mean fault slip at the snapshot"),
            ):  # fmt: skip
                chunks = (16, self.z.size) if len(dims) == 2 else (16,)
                v = i.create_variable(name, dims, float, chunks=chunks, **rows_opts)
                v.attrs.update(units=units, long_name=long_name, coordinates="snapshot_time")
        self.rows = {"fault": 0, "history": 0, "grains": 0, "interface": 0}
        self._layout(f._h5file)
        self.flush("running")

    @staticmethod
    def _coord(group, name, dims, units, long_name, chunk_rows):
        v = group.create_variable(name, dims, float, chunks=(chunk_rows,))
        v.attrs.update(units=units, long_name=long_name)

    def _grow(self, group, dim, var_names, values, count_key):
        i0 = self.rows[count_key]
        i1 = i0 + len(values[var_names[0]])
        if i1 == i0:
            return
        self._resize(count_key, i1)
        for name in var_names:
            group.variables[name][i0:i1, ...] = values[name]
        self.rows[count_key] = i1

    def append_fault(self, time, blocks) -> None:
        """Rows of the root group: ``time`` (k,) and each fault variable (k, n)."""
        if "fault" not in self._appended:
            raise ValueError(f"run file {str(self.path)!r} has no fault (no stations): no "
                             "fault rows to append")  # fmt: skip
        values = {"time": np.asarray(time, float), **{k: np.asarray(blocks[k], float)
                                                      for k in FAULT_VARIABLES}}  # fmt: skip
        self._grow(self._file, "time", ["time", *FAULT_VARIABLES], values, "fault")

    def append_history(self, time, values) -> None:
        """Rows of the ``history`` group: ``time`` (k,) and each history variable (k,)."""
        vals = {"time": np.asarray(time, float)}
        vals.update({k: np.asarray(values[k], float) for k in self._history})
        self._grow(self._file["history"], "time", ["time", *self._history], vals, "history")

    def append_grains(self, time, x, y, damage, vertices=None) -> None:
        """One ``grains`` snapshot (``vertices``: (n_vertices, 2) polygon vertices)."""
        vals = {
            "snapshot_time": np.asarray([time], float),
            "x": np.asarray(x, float)[None],
            "y": np.asarray(y, float)[None],
            "damage": np.asarray(damage, float)[None],
        }
        if vertices is not None:
            vals["vertex_x"] = np.asarray(vertices, float)[None, :, 0]
            vals["vertex_y"] = np.asarray(vertices, float)[None, :, 1]
        self._grow(self._file["grains"], "snapshot", list(vals), vals, "grains")

    def append_interface(self, time, damage_profile, shear_rate_profile, axial_strain,
                         mean_slip) -> None:  # fmt: skip
        """One ``interface`` snapshot."""
        vals = {
            "snapshot_time": np.asarray([time], float),
            "damage_profile": np.asarray(damage_profile, float)[None],
            "shear_rate_profile": np.asarray(shear_rate_profile, float)[None],
            "axial_strain": np.asarray([axial_strain], float),
            "mean_slip": np.asarray([mean_slip], float),
        }
        self._grow(self._file["interface"], "snapshot", list(vals), vals, "interface")

    def flush(self, status: str | None = None) -> None:
        """Write ``status`` (if given) and flush HDF5 to disk: everything appended so far is
        readable by another process, even if this one is killed right after."""
        if status is not None:
            self._file.attrs["status"] = status
        self._file._h5file.flush()  # h5netcdf's File.flush() does not flush HDF5

    def close(self, status: str) -> None:
        if self._file is not None:
            self.flush(status)
            self._file.close()
            self._file = None
