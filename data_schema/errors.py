"""Exceptions of the data schema."""


class SchemaError(ValueError):
    """A run file or catalogue does not follow the labquake schema.

    The message names the offending variable, attribute or column, the value found and what
    was expected.
    """


class MissingGroupError(SchemaError):
    """A run file has no group of that name (``open_run(path, group=...)``): a reader for
    which the group is optional catches this, and lets every other ``SchemaError`` of the
    group (a variable in the wrong unit, ...) reach its caller."""
