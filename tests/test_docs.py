"""The README and every docs page run as written, and every link in them resolves in the repository.

Each page's code blocks run in order in a scratch folder of their own, as a reader would type
them (the conventions are in ``tests/docs_blocks.py``): ``sh`` blocks in bash with this
environment's ``hneuro`` on the PATH and the compiled-derivative cache shared with the default
one (so nothing is compiled twice), ``python`` blocks in one namespace, ``toml`` blocks written
as the file their title names, ``text`` blocks after a block checked against its output. A page
that uses ``$DASK_SCHEDULER`` gets the address of a local Dask cluster started for the tests
(one worker), standing for the reader's own scheduler.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from markdown.extensions.toc import slugify

from hneuro.io.settings import SCHEMAS, markdown_block
from tests.docs_blocks import Block, blocks, file_blocks, script

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(p for p in DOCS.rglob("*.md") if "hooks" not in p.parts)]
LINKED = [*PAGES, ROOT / "experiments" / "README.md"]  # every link checked
CHECKOUT_PARTS = ("docs", "experiments")  # what a checkout block's copy holds
README_MAX_LINES = 250


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


# ------------------------------------------------------------------------------ block running
def _output_matches(expected: str, printed: str) -> str | None:
    """None if every line of ``expected`` matches a line of ``printed`` in order (``…`` = any
    text; a line of ``…`` alone = any lines), else the first line that does not."""
    lines = [line.rstrip() for line in printed.splitlines()]
    i = 0
    for want in expected.splitlines():
        want = want.rstrip()
        if not want or want == "…":
            continue
        pattern = re.compile(".*".join(re.escape(part) for part in want.split("…")))
        while i < len(lines) and not pattern.fullmatch(lines[i]):
            i += 1
        if i == len(lines):
            return want
        i += 1
    return None


def _shell_env(scheduler: str | None) -> dict[str, str]:
    from hneuro.solvers.codegen import cache_dir

    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["HNEURO_CACHE_DIR"] = str(cache_dir())  # the default one, resolved before any change
    env["MPLBACKEND"] = "Agg"
    env.pop("HNEURO_CAMPAIGN_FAULT", None)
    if scheduler:
        env["DASK_SCHEDULER"] = scheduler
    return env


def _run_sh(block: Block, cwd: Path, env: dict[str, str]) -> str:
    proc = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", block.code], cwd=cwd, env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=600)
    assert proc.returncode == 0, f"{block.where}: exit status {proc.returncode}\n{proc.stdout}"
    return proc.stdout


def _run_python(block: Block, namespace: dict) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        # the file name carries the page and line, so a traceback points at the block
        exec(compile(block.code, f"{block.where}", "exec"), namespace)
    return out.getvalue()


def _tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts}


@pytest.fixture(scope="session")
def dask_scheduler():
    """A local Dask cluster for the pages' cluster examples; started only if a page asks."""
    clusters = []

    def address() -> str:
        if not clusters:
            from dask.distributed import LocalCluster

            clusters.append(LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                         dashboard_address=None))
        return clusters[0].scheduler_address

    yield address
    for cluster in clusters:
        cluster.close()


def run_page(page: Path, tmp: Path, scheduler: str | None, monkeypatch) -> list[str]:
    """Run ``page``'s blocks; returns a line per block run (for the test's report)."""
    work = tmp / "work"
    work.mkdir()
    checkout = tmp / "checkout"
    env = _shell_env(scheduler)
    if scheduler:
        monkeypatch.setenv("DASK_SCHEDULER", scheduler)
    monkeypatch.chdir(work)
    namespace: dict = {"__name__": "__docs__"}
    page_blocks = file_blocks(page, ROOT)
    done, printed = [], None
    for n, block in enumerate(page_blocks):
        if block.lang == "text":
            if block.after_code and printed is not None:
                missing = _output_matches(block.code, printed)
                assert missing is None, (f"{block.where}: the output shown does not match; "
                                         f"no line for {missing!r} in:\n{printed}")
            printed = None
            continue
        printed = None
        if block.kind in ("install", "new-user"):
            continue  # .ci/run runs them (test_ci_runs_the_install_blocks checks that it does)
        if block.lang == "toml":
            later = "".join(b.code for b in page_blocks[n + 1:] if b.lang in ("sh", "python"))
            assert block.title in later, f"{block.where}: no later block uses {block.title}"
            (work / block.title).write_text(block.code, encoding="utf-8")
            continue
        if block.kind == "checkout":
            if not checkout.exists():
                for part in CHECKOUT_PARTS:
                    shutil.copytree(ROOT / part, checkout / part,
                                    ignore=shutil.ignore_patterns("__pycache__"))
            before = _tree(checkout)
            printed = _run_sh(block, checkout, env)
            after = _tree(checkout)
            changed = sorted(k for k in before.keys() | after.keys()
                             if before.get(k) != after.get(k))
            assert not changed, f"{block.where}: changed the checkout's committed {changed}"
        elif block.lang == "sh":
            printed = _run_sh(block, work, env)
        else:
            printed = _run_python(block, namespace)
        done.append(f"{block.where} {block.lang}")
    return done


@pytest.mark.parametrize("page", PAGES, ids=_rel)
def test_page_runs_as_written(page, tmp_path, monkeypatch, dask_scheduler):
    text = page.read_text(encoding="utf-8")
    scheduler = dask_scheduler() if "DASK_SCHEDULER" in text else None
    run_page(page, tmp_path, scheduler, monkeypatch)


# ------------------------------------------------------------------------- the conventions
def test_block_conventions_are_enforced():
    shown = blocks("```sh\necho hi\n```\n\n```text\nhi\n```\n"
                   '```toml title="a.toml"\nx = 1\n```\n```text\nfigure\n```\n')
    assert [(b.lang, b.after_code) for b in shown] == [
        ("sh", False), ("text", True), ("toml", False), ("text", False)]
    assert shown[2].title == "a.toml"
    marked = blocks("<!-- docs-test: checkout -->\n```sh\nls\n```\n")
    assert marked[0].kind == "checkout"
    for bad, why in (("```\nls\n```\n", "language"),
                     ("```bash\nls\n```\n", "language"),
                     ("```toml\nx = 1\n```\n", "title"),
                     ("<!-- docs-test: skip -->\n```sh\nls\n```\n", "marker"),
                     ("<!-- docs-test: checkout -->\n```python\nx\n```\n", "sh block"),
                     ("<!-- docs-test: checkout -->\n\ntext\n```sh\nls\n```\n", "marker"),
                     ("- item\n\n  ```sh\n  ls\n  ```\n", "indented")):
        with pytest.raises(ValueError, match=why):
            blocks(bad)


def test_output_matching():
    printed = "dask: 1 worker(s) at tcp://x:1\nline two\n4 trial(s) run in 3.1 s\n"
    assert _output_matches("dask: 1 worker(s) at …\n…\n4 trial(s) run in … s", printed) is None
    assert _output_matches("4 trial(s) run in … s\ndask: …", printed) == "dask: …"  # order
    assert _output_matches("line", printed) == "line"  # a whole line, not a part of one


def test_pages_hold_code_to_run():
    counts = {}
    for page in PAGES:
        page_blocks = file_blocks(page, ROOT)
        counts[_rel(page)] = sum(b.lang in ("sh", "python") for b in page_blocks)
    assert counts["README.md"] >= 2 and counts["docs/getting-started.md"] >= 2
    assert sum(counts.values()) >= 20


def test_ci_runs_the_install_blocks():
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    for kind in ("install", "new-user"):
        assert f"tests/docs_blocks.py {kind}" in ci, f".ci/run does not run the {kind} blocks"
        assert script(kind, [ROOT / "README.md"]).strip()  # the README has some
    readme = file_blocks(ROOT / "README.md", ROOT)
    new_user = [b for b in readme if b.kind == "new-user"]
    assert any("hneuro run" in b.code for b in new_user)
    assert len([line for b in new_user for line in b.code.splitlines() if line.strip()]) == 3


def test_readme_is_short_and_starts_with_install():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= README_MAX_LINES
    head = "\n".join(text.splitlines()[:60])
    assert "make demo" in head and "make test" in head and "pip install ." in head
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    assert re.search(r"^demo:", makefile, re.M) and re.search(r"^test:", makefile, re.M)
    assert "mkdocs build --strict" in makefile


# ---------------------------------------------------------------------- generated content
def test_configuration_page_is_the_schema():
    text = (DOCS / "configuration.md").read_text(encoding="utf-8")
    for name, schema in SCHEMAS.items():
        m = re.search(rf"^## (?P<title>[^\n]*)\n\n(?P<block><!-- schema:{name} -->.*?"
                      rf"<!-- /schema:{name} -->)", text, re.S | re.M)
        assert m, f"docs/configuration.md has no '## {schema.title}' then <!-- schema:{name} -->"
        assert m["title"] == schema.title
        assert m["block"] == markdown_block(schema), (
            f"docs/configuration.md's {name} table is stale: paste "
            f"`hneuro schema {name} --format markdown`")
    assert text.count("<!-- schema:") == len(SCHEMAS)


def test_stated_default_form_is_the_schemas():
    text = (DOCS / "safety-forms.md").read_text(encoding="utf-8")
    stated = re.findall(r"The default form is `([\w-]+)`", text)
    assert stated == [SCHEMAS["scenario"].default("controller.safety")]


# ------------------------------------------------------------------------------------ links
_CODE_FENCE = re.compile(r"^```.*?^```[ \t]*$", re.M | re.S)
_CODE_SPAN = re.compile(r"(`+)(?P<code>.+?)\1", re.S)
_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\((?P<target>[^)\s]+)(?:\s+\"[^\"]*\")?\)")
_REFERENCE = re.compile(r"^\s*\[[^\]]+\]:\s*(?P<target>\S+)", re.M)
_HTML = re.compile(r"""(?:href|src)\s*=\s*["'](?P<target>[^"']+)["']""")
_REPO_PATH = re.compile(r"^(?:hneuro|solvers|viz|tests|experiments|docs|urdf|campaigns|\.ci)/"
                        r"[\w./*-]*$")


def _prose(text: str) -> str:
    """``text`` without fenced blocks and code spans (their brackets are not links)."""
    return _CODE_SPAN.sub("", _CODE_FENCE.sub("", text))


def _anchors(path: Path) -> set[str]:
    """The heading anchors MkDocs gives a page (toc's slugify, ``_1`` for repeats) and explicit
    ``{#id}`` attributes."""
    text = _CODE_FENCE.sub("", path.read_text(encoding="utf-8"))
    found: set[str] = set(re.findall(r"\{#([\w-]+)\}", text))
    counts: dict[str, int] = {}
    for m in re.finditer(r"^#{1,6}\s+(?P<title>.+?)\s*#*\s*$", text, re.M):
        title = re.sub(r"\{#[\w-]+\}", "", m["title"])
        title = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", title)  # a link's text only
        slug = slugify(title.replace("`", ""), "-")
        n = counts.get(slug, 0)
        counts[slug] = n + 1
        found.add(slug if n == 0 else f"{slug}_{n}")
    return found


def _ignored(path: Path) -> bool:
    proc = subprocess.run(["git", "check-ignore", "-q", str(path)], cwd=ROOT,
                          capture_output=True)
    return proc.returncode == 0


def link_problems(page: Path, text: str | None = None) -> list[str]:
    """What is wrong with the links of ``page`` (its ``text``, read if not given)."""
    text = page.read_text(encoding="utf-8") if text is None else text
    prose = _prose(text)
    targets = [m["target"] for rx in (_LINK, _REFERENCE, _HTML) for m in rx.finditer(prose)]
    problems = []
    for target in targets:
        where = f"{_rel(page)}: ({target})"
        if re.match(r"^[a-zA-Z][\w+.-]*:", target) or target.startswith(("/", "\\")):
            problems.append(f"{where} points outside the repository")
            continue
        path_part, _, anchor = target.partition("#")
        file = (page.parent / path_part).resolve() if path_part else page
        if ROOT not in (file, *file.parents):
            problems.append(f"{where} leaves the repository")
        elif not file.exists():
            problems.append(f"{where} is missing")
        elif _ignored(file):
            problems.append(f"{where} is an ignored (generated, uncommitted) file")
        elif anchor and (file.suffix != ".md" or anchor not in _anchors(file)):
            problems.append(f"{where}: no heading #{anchor} in {_rel(file)}")
    for m in _CODE_SPAN.finditer(_CODE_FENCE.sub("", text)):
        code = m["code"].strip().rstrip(".,;:")
        if _REPO_PATH.match(code) and "<" not in code:
            if not list(ROOT.glob(code.rstrip("/"))):
                problems.append(f"{_rel(page)}: `{code}` names no file of the repository")
    return problems


@pytest.mark.parametrize("page", LINKED, ids=_rel)
def test_links_resolve_in_the_repository(page):
    assert link_problems(page) == []


def test_link_check_finds_bad_links():
    page = DOCS / "probe.md"  # not written: its text is given
    text = ("[a](getting-started.md) [b](https://example.org) [c](missing.md) "
            "[d](getting-started.md#no-such-heading) [e](getting-started.md#quick-start) "
            "[f](../experiments/default/report.md) `tests/no_such_test.py` `docs/speed.md` "
            "`[x](not-a-link.md)`\n")
    problems = link_problems(page, text)
    assert len(problems) == 4, problems
    assert any("https://example.org) points outside" in p for p in problems)
    assert any("(missing.md) is missing" in p for p in problems)
    assert any("no heading #no-such-heading" in p for p in problems)
    assert any("tests/no_such_test.py" in p for p in problems)


def test_architecture_layout_names_existing_files():
    text = (DOCS / "architecture.md").read_text(encoding="utf-8")
    layout = next(b for b in blocks(text) if b.lang == "text")
    folder = None
    missing = []
    for line in layout.code.splitlines():
        top = re.match(r"^(\S+)\s", line)
        if top and top[1].endswith("/"):  # a folder, its files on the lines below
            folder = ROOT / top[1]
            names = re.findall(r"([\w.]+\.(?:py|urdf|toml))", line[len(top[1]):])
        elif top:  # a file of its own
            names = []
            if not (ROOT / top[1]).exists():
                missing.append(top[1])
        else:
            names = re.findall(r"([\w.]+\.(?:py|urdf|toml))", line)
        for name in names:
            if folder is not None and not (folder / name).exists() and not list(
                    folder.rglob(name)):
                missing.append(f"{folder.relative_to(ROOT)}/{name}")
    assert missing == []


def test_mkdocs_config_names_the_pages_that_exist():
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    nav = set(re.findall(r":\s+([\w/-]+\.md)\s*$", config, re.M))
    pages = {p.relative_to(DOCS).as_posix() for p in PAGES if DOCS in p.parents}
    assert pages <= nav, f"pages missing from mkdocs.yml's nav: {sorted(pages - nav)}"
    assert nav - pages == {"experiments/README.md"}  # added to the site by docs/hooks


def test_stated_walk_solver_is_the_clis():
    from hneuro.cli import build_parser

    text = (DOCS / "walking.md").read_text(encoding="utf-8")
    stated = re.findall(r"`hneuro walk` solves with ([\w]+) unless `--solver`", text)
    args = build_parser().parse_args(["walk", "example", "--out", "x"])
    assert [s.lower() for s in stated] == [args.solver]
