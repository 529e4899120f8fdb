"""The README's Python snippets run as written, and its command lines parse.

The ```python blocks of README.md run in order in one namespace (later blocks use the names of
earlier ones, as in a reader's session), in a temporary current folder that holds the one file
the snippets name as the reader's own (``my_scenario.toml``). A block right after
``<!-- readme-test: skip (reason) -->`` is not run — the reason is required — but its imports must
resolve and every ``hneuro.<name>`` it uses must exist. The ``hneuro ...`` lines of the ```sh
blocks must parse with the CLI's parser and name bundled subjects and campaigns that exist.
"""

from __future__ import annotations

import ast
import importlib
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import pytest

import hneuro
from hneuro.cli import build_parser
from hneuro.io.bundled import resolve_campaign, resolve_subject

README = Path(__file__).resolve().parents[1] / "README.md"
_FENCE = re.compile(r"^```(?P<lang>\w*)\n(?P<code>.*?)^```[ \t]*$", re.M | re.S)
_MARKER = "readme-test"
_SKIP = re.compile(r"^<!--\s*readme-test:\s*skip\s*\((?P<reason>.*\S.*)\)\s*-->$")
# The reader's own input files that the snippets name; the harness writes them.
_READER_FILES = {"my_scenario.toml": "[obstacle]\nradius_m = 0.04   # m\n"}


@dataclass(frozen=True)
class Block:
    """One fenced block of the README: language, code, line of its opening fence (1-based) and
    the reason it is skipped (None: it runs)."""

    lang: str
    code: str
    line: int
    skip: str | None


def readme_blocks(text: str) -> list[Block]:
    """The fenced blocks of ``text``; a malformed or misplaced skip marker raises ValueError."""
    blocks = []
    for m in _FENCE.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        before = text[:m.start()].rstrip("\n").rsplit("\n", 1)[-1].strip()
        skip = None
        if _MARKER in before:
            marker = _SKIP.match(before)
            if marker is None or m["lang"] != "python":
                raise ValueError(f"README.md:{line - 1}: a skip marker must read "
                                 "<!-- readme-test: skip (reason) --> right before a python block")
            skip = marker["reason"]
        blocks.append(Block(m["lang"], m["code"], line, skip))
    markers = text.count(_MARKER)
    if markers != sum(b.skip is not None for b in blocks):
        raise ValueError(f"README.md: {markers} {_MARKER} marker(s), not all right before a block")
    return blocks


BLOCKS = readme_blocks(README.read_text(encoding="utf-8"))
PYTHON = [b for b in BLOCKS if b.lang == "python"]


def test_extraction_finds_blocks_and_markers():
    text = ("a\n```python\nx = 1\n```\n"
            "<!-- readme-test: skip (slow (10 min)) -->\n```python\ny\n```\n")
    blocks = readme_blocks(text)
    assert [(b.line, b.skip) for b in blocks] == [(2, None), (6, "slow (10 min)")]
    with pytest.raises(ValueError, match="skip marker"):
        readme_blocks("<!-- readme-test: skip () -->\n```python\ny\n```\n")  # no reason given
    with pytest.raises(ValueError, match="marker"):
        readme_blocks("<!-- readme-test: skip (x) -->\n\ntext\n```python\ny\n```\n")
    assert len(PYTHON) >= 3 and sum(b.skip is None for b in PYTHON) >= 2


def test_python_snippets_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for name, text in _READER_FILES.items():
        (tmp_path / name).write_text(text)
    namespace: dict = {"__name__": "__readme__"}
    for block in PYTHON:
        if block.skip is None:
            # The file name carries the README line, so a traceback points at the snippet.
            exec(compile(block.code, f"README.md:{block.line + 1}", "exec"), namespace)
    assert (tmp_path / "out" / "run" / "summary.json").is_file()  # result.save("out/run")
    printed = capsys.readouterr().out.split()
    assert [w for w in printed if w in ("robust", "nominal", "euclidean")] == \
        ["robust", "nominal", "euclidean"]


def _names_used(tree: ast.AST) -> tuple[list[tuple[str, str | None]], set[str]]:
    """(module, imported name or None) of every import, and every ``hneuro.<attr>`` used."""
    imports: list[tuple[str, str | None]] = []
    attrs: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imports += [(alias.name, None) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            imports += [(node.module, alias.name) for alias in node.names]
        elif (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
              and node.value.id == "hneuro"):
            attrs.add(node.attr)
    return imports, attrs


@pytest.mark.parametrize("block", [b for b in PYTHON if b.skip], ids=lambda b: f"line{b.line}")
def test_skipped_snippets_name_what_exists(block):
    imports, attrs = _names_used(ast.parse(block.code, f"README.md:{block.line + 1}"))
    for module, name in imports:
        mod = importlib.import_module(module)
        assert name is None or hasattr(mod, name), f"README.md:{block.line}: {module}.{name}"
    missing = sorted(a for a in attrs if not hasattr(hneuro, a))
    assert not missing, f"README.md:{block.line}: hneuro has no {missing}"


def _readme_commands() -> list[tuple[int, str]]:
    found = []
    for block in BLOCKS:
        if block.lang == "sh":
            for i, line in enumerate(block.code.splitlines()):
                if line.startswith("hneuro "):
                    found.append((block.line + 1 + i, line))
    return found


def test_command_lines_parse_and_name_bundled_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # bare names must resolve to bundled files, not to files here
    commands = _readme_commands()
    assert len(commands) >= 10
    parser = build_parser()
    names = 0
    for line_no, line in commands:
        argv = shlex.split(line, comments=True)[1:]
        try:
            args = parser.parse_args(argv)
        except SystemExit:
            pytest.fail(f"README.md:{line_no}: does not parse: {line}")
        for attr, resolve in (("subject", resolve_subject), ("spec", resolve_campaign)):
            value = getattr(args, attr, None)
            if value is not None and not str(value).endswith(".toml"):  # .toml: the reader's
                resolve(value)  # raises ConfigError for a name that is not bundled
                names += 1
    assert names >= 5
