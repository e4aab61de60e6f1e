"""What a labquake run file and a catalogue are, with validators (contract v1).

Run files: :func:`open_run`, :func:`validate_run`, :func:`write_run`; :func:`open_run_tree`
opens a whole run file as one ``xarray.DataTree`` (which ``xarray.open_datatree`` refuses:
the groups' ``time`` dimensions differ).
Catalogues: :data:`EVENT_COLUMNS` (and extensions), :func:`validate_catalog`,
:func:`read_catalog`, :func:`write_catalog`; :func:`check_catalogue_of_run` refuses the
catalogue of another run.  Every failure raises :class:`SchemaError`
naming the variable, attribute or column, the value found and what was expected.
"""

from .catalog import (
    EVENT_COLUMNS,
    EXTRA_EVENT_COLUMNS,
    FAMILY_COLUMNS,
    QUAKEML_COLUMNS,
    ROLES,
    Column,
    column_units,
    empty_catalog,
    validate_catalog,
)
from .catalog_io import in_schema_units, read_catalog, write_catalog
from .errors import SchemaError
from .match import check_catalogue_of_run
from .run import (
    DEFAULT_TIME_ORIGIN,
    GROUP_VARIABLES,
    GROUPS,
    ROOT_VARIABLES,
    SCHEMA_VERSION,
    Var,
    open_run,
    parse_time_origin,
    time_weights,
    validate_run,
    write_run,
)
from .tree import open_run_tree

__all__ = [
    "DEFAULT_TIME_ORIGIN",
    "EVENT_COLUMNS",
    "EXTRA_EVENT_COLUMNS",
    "FAMILY_COLUMNS",
    "GROUPS",
    "GROUP_VARIABLES",
    "QUAKEML_COLUMNS",
    "ROLES",
    "ROOT_VARIABLES",
    "SCHEMA_VERSION",
    "Column",
    "SchemaError",
    "Var",
    "check_catalogue_of_run",
    "column_units",
    "empty_catalog",
    "in_schema_units",
    "open_run",
    "open_run_tree",
    "parse_time_origin",
    "read_catalog",
    "time_weights",
    "validate_catalog",
    "validate_run",
    "write_catalog",
    "write_run",
]
