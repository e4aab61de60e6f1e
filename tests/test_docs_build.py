"""The documentation site builds with warnings as errors, nitpicky (every cross-reference
resolves), tutorials executed (docs/README.md).

The build needs the ``docs`` extra (``pip install -e ".[docs]"``) and skips without it; the
generated reference pages (commands, scene keys, schema: ``docs/_ext/labquake_docs.py``)
are checked without Sphinx, so that a new option, scene key or column that they would
miss fails here too.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _generators():
    spec = importlib.util.spec_from_file_location(
        "labquake_docs_under_test", DOCS / "_ext" / "labquake_docs.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _subparsers(parser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices
    return {}


@pytest.mark.parametrize(
    "page, marker",
    [("cli.md", "cli"), ("scenes.md", "scenes"), ("schema.md", "schema")],
)
def test_generated_pages_ask_for_their_part(page, marker):
    text = (DOCS / page).read_text(encoding="utf-8")
    assert _generators().MARKER.findall(text) == [marker]


def _conf_value(name: str):
    """The literal value docs/conf.py assigns to ``name`` (read, not executed)."""
    import ast

    tree = ast.parse((DOCS / "conf.py").read_text(encoding="utf-8"))
    return next(
        ast.literal_eval(node.value)
        for node in tree.body
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == name
    )


def test_api_pages_are_the_modules_conf_documents():
    """docs/api/index.md asks autosummary for the modules that docs/conf.py's API_MODULES
    names (the one lists what each object's home is from)."""
    import re

    listed = _conf_value("API_MODULES")
    page = (DOCS / "api" / "index.md").read_text(encoding="utf-8")
    assert re.findall(r"^   (labquake[\w.]*)$", page, re.MULTILINE) == listed


def test_the_build_is_nitpicky_and_its_exceptions_are_still_needed():
    """conf.py's UNRESOLVED_REFERENCES lets the nitpicky build pass over references that
    docstrings make to objects the API reference does not document; an entry whose role is
    no longer in its file is stale (remove it there)."""
    import re

    assert _conf_value("nitpicky") is True
    unresolved = _conf_value("UNRESOLVED_REFERENCES")
    stale = []
    for name, refs in unresolved.items():
        text = (ROOT / name).read_text(encoding="utf-8")
        for role, target in refs:
            kind = role.split(":", 1)[1]
            # :func:`target`, :func:`~target`, :func:`title <target>`
            if not re.search(rf":{kind}:`(?:[~!]?|[^`<]*<){re.escape(target)}>?`", text):
                stale.append(f"{name}: {role} {target}")
    assert stale == [], "no longer in their files: remove them from docs/conf.py"


def test_cli_reference_has_every_command_and_option():
    from labquake.cli import build_parser

    text = _generators().cli_markdown()
    commands = _subparsers(build_parser())
    assert commands, "no subcommands found"
    for name, sub in commands.items():
        assert f"(cli-{name})=\n## `labquake {name}`" in text
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            for option in action.option_strings or [action.metavar or action.dest]:
                assert f"`{option}`" in text, f"labquake {name}: {option} missing"


def test_scene_reference_has_every_kind_key_and_bundled_scene():
    from labquake.solver.scenes import SCENE_KINDS, bundled_scenes

    text = _generators().scenes_markdown()
    for kind, cls in SCENE_KINDS.items():
        section = text.split(f"(scene-kind-{kind})=", 1)[1].split("(scene-kind-", 1)[0]
        for f in fields(cls):
            assert f"| `{f.name}` |" in section, f"{kind}: key {f.name} missing"
    for name in bundled_scenes():
        assert f"| `{name}` |" in text


def test_scene_defaults_are_the_dataclass_defaults():
    """The table shows a default as the source spells it: it must be the same number."""
    import re

    from labquake.solver.scenes import SCENE_KINDS

    text = _generators().scenes_markdown()
    for kind, cls in SCENE_KINDS.items():
        section = text.split(f"(scene-kind-{kind})=", 1)[1].split("(scene-kind-", 1)[0]
        for f in fields(cls):
            if isinstance(f.default, bool) or not isinstance(f.default, int | float):
                continue
            shown = re.search(rf"^\| `{f.name}` \| [^|]+ \| `([^`]+)` \|", section, re.M)
            assert shown, f"{kind}.{f.name}: no default shown"
            assert float(shown.group(1)) == f.default, (kind, f.name, shown.group(1))


def test_schema_reference_has_every_variable_and_column():
    from labquake import data_schema as schema

    text = _generators().schema_markdown()
    names = list(schema.ROOT_VARIABLES)
    names += [v for group in schema.GROUP_VARIABLES.values() for v in group]
    names += [c.name for c in schema.EVENT_COLUMNS + schema.EXTRA_EVENT_COLUMNS]
    names += [c.name for c in schema.FAMILY_COLUMNS + schema.QUAKEML_COLUMNS]
    for name in names:
        assert f"| `{name}` |" in text, name


@pytest.mark.slow
def test_sphinx_build_has_no_warnings(tmp_path):
    for module in ("sphinx", "myst_nb", "numpydoc", "furo", "ipykernel"):
        pytest.importorskip(module, reason='the docs extra: pip install -e ".[docs]"')
    out = tmp_path / "html"
    command = [sys.executable, "-m", "sphinx", "-W", "-n", "--keep-going", "-q", "-b", "html",
               "-d", str(tmp_path / "doctrees"), str(DOCS), str(out)]  # fmt: skip
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=1200)
    log = (done.stdout + done.stderr)[-6000:]
    assert done.returncode == 0, f"sphinx-build failed:\n{log}"
    tutorials = sorted(p.stem for p in (DOCS / "tutorials").glob("*.ipynb"))
    assert {"first_lab_quake", "campaign_report", "catalogue_quakeml"} <= set(tutorials)
    for page in ("index", "cli", "scenes", "schema", "api/index",
                 *(f"tutorials/{name}" for name in tutorials)):  # fmt: skip
        assert (out / f"{page}.html").is_file(), page
    # the notebooks ran: their figures are in the pages
    for name in tutorials:
        assert "<img" in (out / "tutorials" / f"{name}.html").read_text(), name
