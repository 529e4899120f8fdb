"""The fenced code blocks of the README and the docs, and how each one is run.

Standard library only: ``.ci/run`` runs this file with the system's ``python3`` before any
virtual environment exists, to print the blocks a new user runs first.

A block is a top-level fence (```` ```lang attributes ````, unindented). Its language says what
it is, and every block has one of these:

- ``sh``: commands; ``tests/test_docs.py`` runs the page's blocks in order, in one scratch folder
  per page, and a ``text`` block right after one must match what it printed.
- ``python``: the same, in one namespace per page.
- ``toml`` with ``title="NAME"``: a file the test writes as NAME in the page's folder before the
  next block runs; a later block of the page must use NAME.
- ``text``: not run. Right after an ``sh`` or ``python`` block it is that block's output, which
  the test checks: each line must match a line printed, in order, ``…`` standing for any text (a
  line of ``…`` alone for any lines). Elsewhere it is a figure, such as the package layout.

A comment right before a fence, ``<!-- docs-test: KIND -->``, runs that block elsewhere:

- ``install``: by ``.ci/run``, in a fresh copy of the clone with a fresh virtual environment
  active (``python3 tests/docs_blocks.py install FILES…`` prints these blocks);
- ``new-user``: by ``.ci/run``, with that installation, in an empty folder;
- ``checkout``: by ``tests/test_docs.py``, in a copy of the checkout's ``docs/`` and
  ``experiments/``; the block must leave every file of the copy as it was (a regenerated report
  equal to the committed one).
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass
from pathlib import Path

LANGUAGES = ("sh", "python", "toml", "text")
KINDS = ("install", "new-user", "checkout")
_FENCE = re.compile(r"^```(?P<info>[^\n`]*)\n(?P<code>.*?)^```[ \t]*$", re.M | re.S)
_MARKER = re.compile(r"^<!--\s*docs-test:\s*(?P<kind>[\w-]+)\s*-->$")
_TITLE = re.compile(r'title="(?P<title>[^"]+)"')


@dataclass(frozen=True)
class Block:
    """One fenced block: its file, the line of its opening fence (1-based), language, title (a
    toml block's file name), the ``docs-test`` kind before it (None: run by the page's test) and
    its code. ``after_code`` is true when the block before it, with nothing but blank lines
    between, is an ``sh`` or ``python`` block (a ``text`` block there is that block's output)."""

    file: str
    line: int
    lang: str
    title: str | None
    kind: str | None
    code: str
    after_code: bool

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line}"


def blocks(text: str, file: str = "<text>") -> list[Block]:
    """The fenced blocks of ``text``; a block without a known language, a misplaced or unknown
    ``docs-test`` marker, or an indented fence raises ValueError naming the line."""
    for i, line in enumerate(text.splitlines(), 1):
        if re.match(r"^\s+```", line):
            raise ValueError(f"{file}:{i}: an indented fence: the docs' blocks are unindented, "
                             "so that every one of them is run or checked")
    found: list[Block] = []
    previous_end = None
    for m in _FENCE.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        info = m["info"].strip()
        lang = info.split()[0] if info else ""
        if lang not in LANGUAGES:
            raise ValueError(f"{file}:{line}: a block's language must be one of {LANGUAGES}, "
                             f"not {lang or 'none'!r}")
        title = _TITLE.search(info)
        if lang == "toml" and title is None:
            raise ValueError(f'{file}:{line}: a toml block needs title="FILE.toml"')
        before = text[:m.start()].rstrip("\n").rsplit("\n", 1)[-1].strip()
        kind = None
        if "docs-test" in before:
            marker = _MARKER.match(before)
            if marker is None or marker["kind"] not in KINDS:
                raise ValueError(f"{file}:{line - 1}: a marker reads <!-- docs-test: KIND -->, "
                                 f"KIND one of {KINDS}")
            if lang != "sh":
                raise ValueError(f"{file}:{line - 1}: a docs-test marker goes before an sh block")
            kind = marker["kind"]
        after_code = (previous_end is not None and not text[previous_end:m.start()].strip()
                      and found[-1].lang in ("sh", "python"))
        found.append(Block(file, line, lang, title["title"] if title else None, kind, m["code"],
                           after_code))
        previous_end = m.end()
    markers = len(re.findall(r"docs-test", text))
    if markers != sum(b.kind is not None for b in found):
        raise ValueError(f"{file}: {markers} docs-test marker(s), not all right before a block")
    return found


def file_blocks(path: Path, root: Path | None = None) -> list[Block]:
    name = path.relative_to(root).as_posix() if root else str(path)
    return blocks(path.read_text(encoding="utf-8"), name)


def script(kind: str, paths: list[Path]) -> str:
    """The blocks of ``kind`` in ``paths``, in order, each once, as one shell script."""
    seen: list[str] = []
    for path in paths:
        for block in file_blocks(path):
            if block.kind == kind and block.code not in seen:
                seen.append(block.code)
    if not seen:
        raise ValueError(f"no block marked docs-test: {kind} in {[str(p) for p in paths]}")
    return "".join(f"# docs-test: {kind}\n{code}" for code in seen)


if __name__ == "__main__":
    if len(sys.argv) < 3 or sys.argv[1] not in ("install", "new-user"):
        sys.exit("usage: python3 tests/docs_blocks.py install|new-user FILE.md…")
    try:
        print(script(sys.argv[1], [Path(p) for p in sys.argv[2:]]), end="")
    except (OSError, ValueError) as exc:
        sys.exit(f"docs_blocks: {exc}")
