"""A whole run file as one :class:`xarray.DataTree`.

``xarray.open_datatree`` refuses a run file: a child group's dimensions must align with its
parent's, and the ``history`` group's ``time`` (one sample per history interval) is not the
root's ``time`` (one per station sample), so it raises ``ValueError: group '/history' is
not aligned with its parents``.  The file format keeps these names (contract v1);
:func:`open_run_tree` renames, in the tree only, what a group shares with the root group:
a dimension of the root (``time``, ``x``) and a variable named as a root coordinate (the
``grains`` group's centroid ``x``, which the root's ``x`` coordinate would otherwise hide
in the tree), and the other of a pair so renamed (the centroid ``y``, beside it).
"""

from __future__ import annotations

import json
from pathlib import Path

import xarray as xr

from .errors import SchemaError
from .run import GROUPS, validate_run

__all__ = ["RENAMED_ATTR", "open_run_tree"]

RENAMED_ATTR = "renamed"  # group attribute: JSON {name in the file: name in the tree}


def _renames(group: str, ds: xr.Dataset, root: xr.Dataset) -> dict:
    """``{old: new}`` for the dimensions and variables of ``ds`` (group ``group``) that
    the root shares: ``<group>_<name>`` (with ``_`` added until it is free)."""
    shared = set(root.dims) | set(root.coords)
    taken = set(ds.dims) | set(ds.variables)
    # a pair of coordinates renamed together: grains_x beside grains_y, not beside y
    pairs = {"x": "y", "y": "x", "vertex_x": "vertex_y", "vertex_y": "vertex_x"}
    rename = {n for n in [*ds.dims, *ds.variables] if n in shared}
    rename |= {pairs[n] for n in rename if n in pairs and pairs[n] in ds.variables}
    out = {}
    for name in [*ds.dims, *ds.variables]:
        if name in rename and name not in out:
            new = f"{group}_{name}"
            while new in taken or new in shared:
                new += "_"
            taken.add(new)
            out[name] = new
    return out


def open_run_tree(path, *, chunks=None, validate: bool = True) -> xr.DataTree:
    """Open a run file (lazily) as one :class:`xarray.DataTree`, its groups aligned.

    ``xarray.open_datatree(path, engine="h5netcdf")`` refuses a run file ("group
    '/history' is not aligned with its parents": the ``history`` group's ``time`` is not
    the root's).  Here every group other than the root has the dimensions it shares with
    the root group, and the variables named as the root's coordinates, renamed
    ``<group>_<name>``: ``history_time`` (dimension and coordinate), ``grains_x`` and
    ``grains_y`` (the grain centroids, whose ``x`` the root's station coordinate ``x``
    would hide; ``y`` goes with it).  Each renamed
    group records what it renamed in its attribute ``renamed``, JSON text
    ``{"time": "history_time"}`` (name in the file -> name in the tree).  Nothing else
    changes: values, ``units`` and ``long_name`` are the file's, and the file is not
    written to.

    Parameters
    ----------
    path : str or os.PathLike
        A labquake run file.
    chunks : optional
        Passed to :func:`xarray.open_groups` (Dask chunks); by default data stay on disk
        until accessed.
    validate : bool
        Check the root group and the ``history``, ``interface`` and ``grains`` groups
        against the schema (:func:`validate_run`) first, as :func:`open_run` does.

    Returns
    -------
    xarray.DataTree
        The root group at ``/``, each group at ``/<group>``; ``tree.close()`` (or
        ``with``) closes the file.

    Raises
    ------
    FileNotFoundError
        No such file.
    SchemaError
        Not a readable netCDF-4/HDF5 file, or (``validate``) a group that breaks the
        schema, named with the file.

    Examples
    --------
    >>> tree = open_run_tree("run.nc")  # doctest: +SKIP
    >>> tree["history"]["sigma1"].dims  # doctest: +SKIP
    ('history_time',)
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"run file {str(path)!r} does not exist")
    try:
        groups = xr.open_groups(path, engine="h5netcdf", chunks=chunks)
    except OSError as exc:
        raise SchemaError(f"{str(path)!r} is not a readable netCDF-4/HDF5 run file: {exc}") from exc
    try:
        root = groups["/"]
        if validate:
            for key, ds in groups.items():
                name = key.strip("/") or None
                if name is None or name in GROUPS:
                    try:
                        validate_run(ds, group=name)
                    except SchemaError as exc:
                        raise SchemaError(f"{path.name}: {exc}") from None
        aligned = {}
        for key, ds in groups.items():
            mapping = _renames(key.rsplit("/", 1)[-1], ds, root) if key != "/" else {}
            if mapping:
                ds = ds.rename(mapping)
                ds.attrs = {**ds.attrs, RENAMED_ATTR: json.dumps(mapping)}
            aligned[key] = ds
        tree = xr.DataTree.from_dict(aligned)
    except BaseException:
        for ds in groups.values():
            ds.close()
        raise
    for key, ds in groups.items():  # each node closes its own group's file handle
        tree[key].set_close(ds._close)
    return tree
