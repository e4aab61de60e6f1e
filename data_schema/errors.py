"""Exceptions of the data schema."""


class SchemaError(ValueError):
    """A run file or catalogue does not follow the labquake schema.

    The message names the offending variable, attribute or column, the value found and what
    was expected.
    """
