"""The documentation stays inside the repository: the files it names exist, and no file
of the project points to the steering notes (``shared/``, ``PHYSICS.md``, ``ROADMAP.md``)
that a user of the repository does not have; docs/physics.md is the project's own.

The documents read are README.md, the pages of docs/, the how-to guides (docs/howto/) and
the tutorials (docs/tutorials/: Markdown pages, and the Markdown cells of the notebooks).
"""

import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = [
    ROOT / "README.md",
    *sorted((ROOT / "docs").glob("*.md")),
    *sorted((ROOT / "docs" / "howto").glob("*.md")),
    *sorted((ROOT / "docs" / "tutorials").glob("*.md")),
    *sorted((ROOT / "docs" / "tutorials").glob("*.ipynb")),
]
# a repository path in backquotes or a Markdown link target
NAMED = re.compile(
    r"`((?:docs|benchmarks|tests|catalog|stats|solver|data_schema|labquake)/[\w./-]+)`"
    r"|\]\(([^)\s#]+)\)"
)
OUTSIDE = re.compile(r"\bshared/|PHYSICS\.md|ROADMAP\.md")
SOURCES = ("*.md", "*.py", "*.toml", "*.ipynb")


def document_text(path: Path) -> str:
    """A page's Markdown: the file, or a notebook's Markdown cells one after the other."""
    text = path.read_text(encoding="utf-8")
    if path.suffix != ".ipynb":
        return text
    cells = json.loads(text)["cells"]
    return "\n\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")


def _project_files():
    skip = {".venv", ".git", ".ci", "labquake.egg-info", "__pycache__", ".ruff_cache"}
    for pattern in SOURCES:
        for path in ROOT.rglob(pattern):
            parts = set(path.relative_to(ROOT).parts)
            if parts & skip or path == Path(__file__).resolve():
                continue
            yield path


def _pointing_outside():
    out = {}
    for path in _project_files():
        text = path.read_text(encoding="utf-8", errors="replace")
        hits = [m.group() for m in OUTSIDE.finditer(text)]
        if hits:
            out[path.relative_to(ROOT).as_posix()] = hits
    return out


def test_the_documents_name_only_files_that_exist():
    missing = []
    for doc in DOCS:
        for match in NAMED.finditer(document_text(doc)):
            target = match.group(1) or match.group(2)
            if re.match(r"[a-z]+:", target):  # a URL
                continue
            base = ROOT if match.group(1) else doc.parent
            if not (base / target).exists():
                missing.append(f"{doc.relative_to(ROOT)}: {target}")
    assert missing == []


def test_no_file_points_outside_the_repository():
    found = _pointing_outside()
    assert not found, found
    assert (ROOT / "docs" / "physics.md").is_file()


def test_the_how_to_guides_and_tutorials_are_read():
    names = {p.relative_to(ROOT).as_posix() for p in DOCS}
    assert {"docs/howto/simulate.md", "docs/tutorials/catalogue_quakeml.ipynb"} <= names
    notebook = ROOT / "docs" / "tutorials" / "catalogue_quakeml.ipynb"
    assert "](" in document_text(notebook) and '"cells"' not in document_text(notebook)
