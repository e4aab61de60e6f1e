"""Every ```python block of README.md and the Markdown pages of docs/ (docs/*.md,
docs/howto/*.md, docs/tutorials/*.md) runs.

The blocks of one file run in order in one namespace, in a fresh working folder (the files
a block writes are there for the next).  A block may be left out with an HTML comment
``<!-- no-test: why -->`` on the line before its opening fence, only when it needs a long
simulation or a file the user must supply; the comment says which.

The tutorial notebooks (docs/tutorials/*.ipynb) are executed by the documentation build
(tests/test_docs_build.py); here they are read: saved without outputs, and every code cell
is Python that compiles (IPython's ``%`` lines aside).
"""

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```python\s*$")
NO_TEST = re.compile(r"^\s*<!--\s*no-test\b.*-->\s*$")

# Files whose broken blocks this suite found but whose text is edited elsewhere: strict
# xfail, so the test turns red (remove the entry) once the file is fixed.
KNOWN_BROKEN: dict[str, str] = {}


# Files whose blocks run but need a long simulation without saying so (no <!-- no-test -->
# marker yet, their text is edited elsewhere): skipped here, the entry to go when marked.
TOO_LONG: dict[str, str] = {}


def python_blocks(path: Path):
    """``(line, code, skipped)`` of each ```python block: line of the opening fence (1-based)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks, i = [], 0
    while i < len(lines):
        if FENCE.match(lines[i]):
            j = i + 1
            while j < len(lines) and not lines[j].startswith("```"):
                j += 1
            skipped = i > 0 and bool(NO_TEST.match(lines[i - 1]))
            blocks.append((i + 1, "\n".join(lines[i + 1 : j]) + "\n", skipped))
            i = j
        i += 1
    return blocks


DOCS = ROOT / "docs"
# the Markdown documents whose blocks run: README.md, the pages of docs/, the how-to guides
# and any Markdown tutorial
PAGES = [ROOT / "README.md", *sorted(DOCS.glob("*.md")), *sorted(DOCS.glob("howto/*.md")),
         *sorted(DOCS.glob("tutorials/*.md"))]  # fmt: skip
NOTEBOOKS = sorted(DOCS.glob("tutorials/*.ipynb"))


def _documents():
    params = []
    for path in PAGES:
        if not any(not skipped for _, _, skipped in python_blocks(path)):
            continue
        name = path.relative_to(ROOT).as_posix()
        marks = []
        if name in KNOWN_BROKEN:
            marks.append(pytest.mark.xfail(reason=KNOWN_BROKEN[name], strict=True))
        if name in TOO_LONG:
            marks.append(pytest.mark.skip(reason=TOO_LONG[name]))
        params.append(pytest.param(name, id=name, marks=marks))
    return params


def test_block_parser_finds_fences_and_markers(tmp_path):
    doc = tmp_path / "d.md"
    doc.write_text(
        "text\n```python\nx = 1\n```\n<!-- no-test: needs a 2 h run -->\n```python\nboom\n```\n"
        "```bash\nls\n```\n```python\ny = x + 1\n```\n"
    )
    assert python_blocks(doc) == [
        (2, "x = 1\n", False),
        (6, "boom\n", True),
        (12, "y = x + 1\n", False),
    ]


@pytest.mark.parametrize("name", _documents())
def test_snippets_run(name, tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "__doc_snippets__"}
    for line, code, skipped in python_blocks(ROOT / name):
        if skipped:
            continue
        try:
            exec(compile(code, f"{name}:{line}", "exec"), namespace)
        except Exception as exc:
            pytest.fail(f"{name}, block at line {line}: {type(exc).__name__}: {exc}")


def test_the_how_to_guides_and_tutorials_are_read():
    names = {p.relative_to(ROOT).as_posix() for p in PAGES}
    assert {"README.md", "docs/index.md", "docs/howto/simulate.md"} <= names
    assert len(NOTEBOOKS) >= 2


def notebook_cells(path: Path, kind: str) -> list[str]:
    """The source of each cell of ``kind`` (``"code"``, ``"markdown"``) of a notebook."""
    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    return ["".join(c["source"]) for c in cells if c["cell_type"] == kind]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_notebooks_are_saved_without_outputs_and_compile(path):
    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    code = [(i, c) for i, c in enumerate(cells) if c["cell_type"] == "code"]
    ran = [i for i, c in code if c.get("outputs") or c.get("execution_count")]
    assert ran == [], f"{path.name}: cells {ran} have outputs (the build executes the notebooks)"
    for i, code in enumerate(notebook_cells(path, "code")):
        lines = ["" if line.lstrip().startswith("%") else line for line in code.splitlines()]
        compile("\n".join(lines) + "\n", f"{path.name}, code cell {i}", "exec")
