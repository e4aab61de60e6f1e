"""Reference pages generated at build time from the code, so that they cannot go stale.

* ``docs/cli.md``: every ``labquake`` subcommand, from the argparse parsers of
  ``labquake.cli.build_parser`` (usage, description, one row per argument, epilogue).
* ``docs/scenes.md``: the keys of every scene kind, from the frozen dataclasses of
  ``labquake.solver.scenes.SCENE_KINDS`` (type, default, unit and notes from the source),
  and the bundled scenes with the keys each one sets.
* ``docs/schema.md``: the variables of a run file and the columns of a catalogue, from
  ``labquake.data_schema``.
* :func:`constants_rst`: the constants of a module's ``__all__`` for the API pages
  (``docs/conf.py`` hands them to the autosummary templates).

A page asks for a generated part with a MyST comment line of its own,
``% labquake-docs: NAME`` (``cli``, ``scenes``, ``schema``); on Sphinx's ``source-read``
the line is replaced by the generated Markdown (a comment, so that the page still reads
on GitHub and still builds without this extension).  Those pages are rebuilt on every
build, also when their source file did not change.
"""

from __future__ import annotations

import argparse
import ast
import inspect
import io
import os
import re
import textwrap
import tokenize
import tomllib
from contextlib import contextmanager
from dataclasses import MISSING, fields
from importlib import resources
from pathlib import Path

MARKER = re.compile(r"^% labquake-docs: (\w+)[ \t]*$", re.MULTILINE)
_MD_SPECIAL = re.compile(r"([\\`*_{}\[\]<>|$#~])")


def md_escape(text: str) -> str:
    """Plain text (an argparse help string, a comment) as literal Markdown on one line."""
    return _MD_SPECIAL.sub(r"\\\1", " ".join(str(text).split()))


def md_code(text: str) -> str:
    """Inline code that may hold backticks; ``|`` escaped for a table cell."""
    text = str(text)
    fence = "``" if "`" in text else "`"
    pad = " " if text.startswith("`") or text.endswith("`") else ""
    return f"{fence}{pad}{text}{pad}{fence}".replace("|", "\\|")


def rst_block(text: str) -> list[str]:
    """A docstring (reStructuredText, Sphinx roles) embedded in a MyST page."""
    return ["```{eval-rst}", *inspect.cleandoc(text).splitlines(), "```", ""]


# --- the command line ---------------------------------------------------------------


@contextmanager
def _columns(n: int):
    """argparse wraps its help to the terminal's width: a fixed one, for a stable page."""
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(n)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old


def _subcommands(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield name, sub, helps.get(name)


def _argument_row(action: argparse.Action, parser: argparse.ArgumentParser) -> str | None:
    if isinstance(action, argparse._HelpAction) or action.help == argparse.SUPPRESS:
        return None
    if action.option_strings:
        names = ", ".join(md_code(s) for s in action.option_strings)
    else:
        metavar = action.metavar or action.dest
        names = md_code(" ".join(metavar) if isinstance(metavar, tuple) else metavar)
    if action.choices is not None and not isinstance(action, argparse._SubParsersAction):
        value = " \\| ".join(md_code(c) for c in action.choices)
    elif action.nargs == 0:
        value = "(flag)"
    else:
        formatter = parser._get_formatter()
        metavar = formatter._format_args(action, action.dest.upper()) if action.option_strings \
            else formatter._format_args(action, action.dest)  # fmt: skip
        value = md_code(metavar) if action.option_strings else md_escape(_nargs_words(action))
    default = action.default
    if getattr(action, "required", False) and action.option_strings:
        default_text = "required"
    elif (
        default is None
        or default is False
        or default == argparse.SUPPRESS
        or (not action.option_strings)
    ):
        default_text = ""
    else:
        default_text = md_code(repr(default) if isinstance(default, str) else default)
    help_text = action.help or ""
    if "%" in help_text:
        help_text = help_text % {**vars(action), "prog": parser.prog, "default": default}
    return f"| {names} | {value} | {default_text} | {md_escape(help_text)} |"


def _nargs_words(action: argparse.Action) -> str:
    return {None: "", "?": "optional", "*": "any number", "+": "one or more"}.get(
        action.nargs, str(action.nargs)
    )


def cli_markdown() -> str:
    """The reference of the ``labquake`` console script, from its parsers."""
    from labquake.cli import build_parser

    with _columns(88):
        parser = build_parser()
        out = [
            md_escape(parser.description or ""),
            "",
            "```text",
            parser.format_usage().strip(),
            "```",
            "",
            f"`labquake --version` prints the version. The {len(list(_subcommands(parser)))} "
            "subcommands:",
            "",
            "| command | what it does |",
            "|---|---|",
        ]
        for name, _, summary in _subcommands(parser):
            out.append(f"| {{ref}}`labquake {name} <cli-{name}>` | {md_escape(summary or '')} |")
        out.append("")
        for name, sub, summary in _subcommands(parser):
            out += _command_section(f"labquake {name}", sub, summary, level=2)
    return "\n".join(out) + "\n"


def _command_section(title, parser, summary, level) -> list[str]:
    label = "cli-" + "-".join(title.split()[1:])
    out = [f"({label})=", f"{'#' * level} `{title}`", ""]
    if parser.description:
        out += [md_escape(parser.description), ""]
    elif summary:
        out += [md_escape(summary), ""]
    out += ["```text", parser.format_usage().strip(), "```", ""]
    rows = [r for r in (_argument_row(a, parser) for a in parser._actions) if r is not None]
    if rows:
        out += ["| argument | value | default | description |", "|---|---|---|---|", *rows, ""]
    if parser.epilog:
        out += [md_escape(parser.epilog), ""]
    for name, sub, sub_summary in _subcommands(parser):
        out += _command_section(f"{title} {name}", sub, sub_summary, level + 1)
    return out


# --- the scene keys -----------------------------------------------------------------

# ``width``, ``height`` [m]: the keys of a run of backquoted names followed by a unit
_UNIT = re.compile(r"((?:``\w+``(?:,\s*|\s+and\s+|\s*))+)\[([^\]\n]+)\]")


def _units(doc: str) -> dict[str, tuple[str, bool]]:
    """Units stated in a scene module's docstring, ``key`` [unit] or ``a``, ``b`` [unit]:
    ``{key: (unit, stated for that key alone)}``."""
    units: dict[str, tuple[str, bool]] = {}
    for match in _UNIT.finditer(doc or ""):
        keys = re.findall(r"``(\w+)``", match.group(1))
        for key in keys:
            units.setdefault(key, (match.group(2).strip(), len(keys) == 1))
    return units


def scene_units() -> dict[str, str]:
    """The unit of every scene key the scene modules' docstrings state.  A unit stated for
    a key alone wins over one stated for a list of keys (``mesh_growth``, ``mesh_h_max``
    [m] in one module, ``mesh_growth`` [1] in another), across the kinds: a key means the
    same in every kind."""
    from labquake.solver.scenes import SCENE_KINDS

    alone: dict[str, str] = {}
    listed: dict[str, str] = {}
    for cls in SCENE_KINDS.values():
        for key, (unit, single) in _units(inspect.getmodule(cls).__doc__ or "").items():
            (alone if single else listed).setdefault(key, unit)
    return {**listed, **alone}


def _field_source(cls) -> tuple[dict[str, str], dict[str, str], dict[str, str]]:
    """From the class source: each field's default as written (``15.88e-3``, not
    ``0.01588``), the comment after it, and the comment lines above a field that open a
    group of keys (``# contact law (Table 1)``)."""
    source = textwrap.dedent(inspect.getsource(cls))
    comments = {
        tok.start[0]: tok.string.lstrip("#").strip()
        for tok in tokenize.generate_tokens(io.StringIO(source).readline)
        if tok.type == tokenize.COMMENT
    }
    literals, trailing, groups = {}, {}, {}
    body = ast.parse(source).body[0].body
    last = body[0].lineno if body else 1
    for node in body:
        if not isinstance(node, ast.AnnAssign) or not isinstance(node.target, ast.Name):
            last = node.end_lineno or node.lineno
            continue
        name = node.target.id
        if node.value is not None:
            literals[name] = ast.get_source_segment(source, node.value) or ""
        above = [comments[n] for n in range(last + 1, node.lineno) if n in comments]
        if above:
            groups[name] = " ".join(above)
        end = node.end_lineno or node.lineno
        after = [comments[n] for n in range(node.lineno, end + 1) if n in comments]
        if after:
            trailing[name] = " ".join(after)
        last = end
    return literals, trailing, groups


def _default_text(value, literal: str | None = None) -> str:
    """A default as TOML writes it, in the source's spelling where it is a plain number."""
    if value is None:
        return "*(derived)*"
    if isinstance(value, bool):
        return md_code("true" if value else "false")
    if isinstance(value, str):
        return md_code(f'"{value}"')
    if literal and re.fullmatch(r"[-+]?[\d_.]+(?:[eE][-+]?\d+)?", literal):
        return md_code(literal)
    return md_code(repr(value))


def _type_text(tp) -> str:
    text = tp if isinstance(tp, str) else getattr(tp, "__name__", str(tp))
    return md_code(text.replace("NoneType", "None"))


def scene_kind_markdown(kind: str, cls) -> list[str]:
    import labquake.solver

    module = inspect.getmodule(cls)
    units = scene_units()
    literals, trailing, groups = _field_source(cls)

    # documented where the API exports it (labquake.solver.Scene), else in the scenes
    exported = getattr(labquake.solver, cls.__name__, None) is cls
    qualified = f"labquake.solver{'' if exported else '.scenes'}.{cls.__name__}"
    out = [
        f"(scene-kind-{kind})=",
        f'## `kind = "{kind}"`: {{py:class}}`~{qualified}`',
        "",
    ]
    if cls.__doc__:
        out += rst_block(cls.__doc__)
    if module.__doc__ and _units(module.__doc__):
        out += rst_block(module.__doc__)
    header = ["| key | type | default | unit | notes |", "|---|---|---|---|---|"]
    rows: list[str] = []
    for f in fields(cls):
        if f.name in groups:
            if rows:
                out += [*header, *rows, ""]
                rows = []
            out += [f"**{md_escape(groups[f.name])}**", ""]
        default = f.default if f.default is not MISSING else None
        rows.append(
            f"| {md_code(f.name)} | {_type_text(f.type)} | "
            f"{_default_text(default, literals.get(f.name))} | "
            f"{md_escape(units.get(f.name, ''))} | {md_escape(trailing.get(f.name, ''))} |"
        )
    out += [*header, *rows, ""]
    return out


# key = value of a flat TOML file, the value as written (comments after it dropped)
_TOML_LINE = re.compile(r"^(\w+)\s*=\s*([^#\n]*?)\s*(?:#.*)?$", re.MULTILINE)


def _toml_comment(text: str) -> str:
    lines = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    return " ".join(lines)


def bundled_markdown() -> list[str]:
    from labquake.solver.scenes import SCENE_KINDS, bundled_scenes

    out = [
        "| scene | kind | what it is | keys it sets (the others keep their kind's defaults) |",
        "|---|---|---|---|",
    ]
    folder = resources.files("labquake.solver.scenes")
    for name in bundled_scenes():
        text = (folder / f"{name}.toml").read_text(encoding="utf-8")
        data = tomllib.loads(text)
        kind = data.get("kind", "triaxial")
        cls = SCENE_KINDS[kind]
        defaults = {f.name: f.default for f in fields(cls)}
        written = dict(_TOML_LINE.findall(text))
        changed = [
            f"{key} = {written.get(key, repr(value))}"
            for key, value in data.items()
            if key not in ("name", "kind") and defaults.get(key, MISSING) != value
        ]
        keys = ", ".join(md_code(c) for c in changed) or "— (all the kind's defaults)"
        out.append(
            f"| {md_code(name)} | {{ref}}`{kind} <scene-kind-{kind}>` | "
            f"{md_escape(_toml_comment(text))} | {keys} |"
        )
    return [*out, ""]


def scenes_markdown() -> str:
    from labquake.solver.scenes import SCENE_KINDS

    out = ["## Bundled scenes", "", *bundled_markdown()]
    for kind, cls in SCENE_KINDS.items():
        out += scene_kind_markdown(kind, cls)
    return "\n".join(out) + "\n"


# --- the run-file and catalogue schema ---------------------------------------------


def _column_table(columns) -> list[str]:
    kinds = {"i": "int64", "f": "float64", "b": "bool", "O": "text"}
    rows = [
        f"| {md_code(c.name)} | {kinds.get(c.kind, c.kind)} | {md_escape(c.units or '—')} | "
        f"{md_escape(c.long_name)} |"
        for c in columns
    ]
    return ["| column | dtype | unit | meaning |", "|---|---|---|---|", *rows, ""]


def _variable_table(variables) -> list[str]:
    rows = [
        f"| {md_code(name)} | {md_code('(' + ', '.join(v.dims) + ')')} | "
        f"{md_escape(v.units or '—')} | {'yes' if v.required else ''} | "
        f"{md_escape(v.long_name)} |"
        for name, v in variables.items()
    ]
    header = ["| variable | dims | unit | required | meaning |", "|---|---|---|---|---|"]
    return [*header, *rows, ""]


def schema_markdown() -> str:
    """The variables of a run file and the columns of a catalogue, from labquake.data_schema."""
    from labquake import data_schema as schema
    from labquake.data_schema import run

    required = getattr(run, "ROOT_ATTRS_REQUIRED", ())
    out = [
        "## Run file",
        "",
        f'`schema_version = "{schema.SCHEMA_VERSION}"`'
        + (
            f"; required root attributes: {', '.join(md_code(a) for a in required)}."
            if required
            else "."
        ),
        "",
        "### Root group",
        "",
        *_variable_table(schema.ROOT_VARIABLES),
    ]
    for group in schema.GROUPS:
        out += [f"### Group `{group}`", "", *_variable_table(schema.GROUP_VARIABLES[group])]
    out += [
        "## Catalogue",
        "",
        "### Columns of every catalogue (`EVENT_COLUMNS`)",
        "",
        *_column_table(schema.EVENT_COLUMNS),
        "### Added by `detect_events` (`EXTRA_EVENT_COLUMNS`)",
        "",
        *_column_table(schema.EXTRA_EVENT_COLUMNS),
        "### Added by `cluster_events` (`FAMILY_COLUMNS`)",
        "",
        f"Roles: {', '.join(md_code(r) for r in schema.ROLES)}.",
        "",
        *_column_table(schema.FAMILY_COLUMNS),
        "### Read from other tools' QuakeML (`QUAKEML_COLUMNS`)",
        "",
        *_column_table(schema.QUAKEML_COLUMNS),
    ]
    return "\n".join(out) + "\n"


# --- module constants in the API reference -------------------------------------------


def _source_notes(module, name: str) -> list[str]:
    """The docstring after ``NAME = ...`` in ``module`` (Sphinx's attribute docs), else the
    comment on its line or the comment lines just above it."""
    from sphinx.pycode import ModuleAnalyzer

    try:
        analyzer = ModuleAnalyzer.for_module(module.__name__)
        docs = analyzer.find_attr_docs()
    except Exception:  # (no source: nothing to add)
        return []
    if ("", name) in docs:
        return [line for line in docs[("", name)] if line is not None]
    try:
        lines = inspect.getsource(module).splitlines()
    except (OSError, TypeError):
        return []
    for i, line in enumerate(lines):
        if re.match(rf"{re.escape(name)}\s*(:[^=]*)?=", line):
            comment = re.search(r"#\s*(.*)$", line)
            if comment and "noqa" not in comment.group(1):
                return [comment.group(1)]
            above = []
            for prev in reversed(lines[:i]):
                if not prev.startswith("#"):
                    break
                above.insert(0, prev.lstrip("#").strip())
            return [" ".join(above)] if above else []
    return []


def _defining_module(package, obj):
    """The module of ``package`` (itself included) where ``obj`` is bound at the top level
    by an assignment rather than imported: the first one whose source assigns it."""
    import sys

    prefix = package.__name__
    candidates = [m for n, m in sorted(sys.modules.items()) if n == prefix
                  or n.startswith(prefix + ".")]  # fmt: skip
    for module in candidates:
        for name, value in vars(module).items():
            if value is obj:
                try:
                    source = inspect.getsource(module)
                except (OSError, TypeError):
                    continue
                if re.search(rf"^{re.escape(name)}\s*(:[^=\n]*)?=", source, re.MULTILINE):
                    return module
    return package


def _short_value(value) -> str:
    text = repr(value)
    if len(text) <= 72:
        return text
    if isinstance(value, tuple | list | dict):
        kinds = sorted({type(v).__name__ for v in value.values()} if isinstance(value, dict)
                       else {type(v).__name__ for v in value})  # fmt: skip
        return f"<{type(value).__name__} of {len(value)} {'/'.join(kinds)}>"
    return f"<{type(value).__name__}>"


def _is_schema_table(value) -> bool:
    """A tuple of catalogue ``Column``s or a dict of run-file ``Var``s (or of those)."""
    from labquake.data_schema import Column, Var

    items = list(value.values()) if isinstance(value, dict) else value
    if not isinstance(items, list | tuple) or not items:
        return False
    return all(isinstance(v, Column | Var) or (isinstance(v, dict) and _is_schema_table(v))
               for v in items)  # fmt: skip


def constants_rst(module_name: str) -> str:
    """``py:data`` entries for the constants of a module's ``__all__`` (the values that are
    not classes, functions or modules), with the notes of their source."""
    import importlib

    module = importlib.import_module(module_name)
    out = []
    for name in getattr(module, "__all__", ()):
        value = getattr(module, name)
        if inspect.isclass(value) or inspect.isroutine(value) or inspect.ismodule(value):
            continue
        home = _defining_module(module, value)
        notes = _source_notes(home, name) or []
        out += [f".. py:data:: {name}", f"   :value: {_short_value(value)}", ""]
        out += [f"   {line}" if line else "" for line in notes]
        if home is not module:
            out += ["", f"   Defined in ``{home.__name__}``."]
        if _is_schema_table(value):
            out += ["", "   Its entries are tabled in :doc:`/schema`."]
        out.append("")
    return "\n".join(out)


# --- Sphinx -------------------------------------------------------------------------

GENERATORS = {"cli": cli_markdown, "scenes": scenes_markdown, "schema": schema_markdown}


def _source_read(app, docname, source):
    text = source[0]
    if "% labquake-docs:" not in text:
        return

    def generate(match):
        name = match.group(1)
        if name not in GENERATORS:
            raise ValueError(f"{docname}: unknown generated part {name!r}; "
                             f"expected one of {sorted(GENERATORS)}")  # fmt: skip
        return GENERATORS[name]()

    source[0] = MARKER.sub(generate, text)


def _always_outdated(app, env, added, changed, removed):
    """The generated pages follow the code, not their source file: rebuild them."""
    outdated = []
    for docname in env.found_docs:
        if docname in added or docname in changed:
            continue
        try:
            text = Path(env.doc2path(docname)).read_text(encoding="utf-8")
        except OSError:
            continue
        if MARKER.search(text):
            outdated.append(docname)
    return outdated


def setup(app):
    app.connect("source-read", _source_read)
    app.connect("env-get-outdated", _always_outdated)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
