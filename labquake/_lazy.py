"""Lazy package namespaces: a subpackage's public names imported on first use.

``labquake.catalog``, ``labquake.stats`` and ``labquake.solver`` re-export names from
modules that import numba, ObsPy, SciPy and xarray (seconds of start-up).  Importing the
package itself should not pay for them: ``labquake cluster --help`` imports
``labquake.catalog._cli_families`` and must answer in a fraction of a second.  So each
package's ``__init__`` states its exports once, as ordinary relative imports inside an
``if TYPE_CHECKING:`` block (what readers, IDEs and type checkers see), and
:func:`attach` reads that block from the file and imports each name's module when the
name is first looked up (PEP 562).  ``from labquake.catalog import detect_events`` and
``labquake.catalog.detect_events`` work as before; ``dir()`` and ``__all__`` list the
exports.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

__all__ = ["attach"]


def _exports(path: Path) -> dict[str, tuple[str, str | None]]:
    """``{name: (submodule, attribute or None)}`` from the relative imports inside the
    ``if TYPE_CHECKING:`` blocks of the ``__init__`` at ``path`` (attribute None: the
    name is the submodule itself, ``from . import synthetic``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out: dict[str, tuple[str, str | None]] = {}
    for node in tree.body:
        if not (isinstance(node, ast.If) and isinstance(node.test, ast.Name)
                and node.test.id == "TYPE_CHECKING"):  # fmt: skip
            continue
        for stmt in node.body:
            if not (isinstance(stmt, ast.ImportFrom) and stmt.level == 1):
                raise ValueError(
                    f"{path}: the TYPE_CHECKING block of a lazy package holds only relative "
                    f"imports ('from .module import name'); line {stmt.lineno} is not one"
                )
            for alias in stmt.names:
                name = alias.asname or alias.name
                if stmt.module is None:
                    out[name] = (alias.name, None)
                else:
                    out[name] = (stmt.module, alias.name)
    return out


def attach(package: str, init_file: str):
    """``(__getattr__, __dir__, __all__)`` for the package ``package`` whose ``__init__``
    is ``init_file``: each export is imported from its submodule on first access and
    then kept in the package's namespace.  A submodule that is not an export is imported
    on access too (``labquake.catalog.detect``)."""
    exports = _exports(Path(init_file))

    def __getattr__(name: str):
        import sys

        module = sys.modules[package]
        if name in exports:
            sub, attr = exports[name]
            mod = importlib.import_module(f"{package}.{sub}")
            value = mod if attr is None else getattr(mod, attr)
        else:
            try:
                value = importlib.import_module(f"{package}.{name}")
            except ModuleNotFoundError as exc:
                if exc.name != f"{package}.{name}":
                    raise
                raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        setattr(module, name, value)
        return value

    def __dir__():
        import sys

        return sorted(set(vars(sys.modules[package])) | set(exports))

    return __getattr__, __dir__, sorted(exports)
