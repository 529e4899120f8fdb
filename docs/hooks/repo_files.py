"""MkDocs hook: the repository's experiments/ in the site, and links written for the repository.

The pages link the experiments' committed reports as the repository lays them out
(``../experiments/default/report.md`` from ``docs/``), so the same links work in a repository
browser. MkDocs resolves links inside ``docs_dir`` only, so this hook

1. adds every file under the repository's ``experiments/`` to the site, at ``experiments/…``;
2. rewrites each relative link (``<a href>``, ``<img src>``) whose target, resolved from the
   page's real place in the repository, is one of the site's files, to that file's place in the
   site — in the docs' pages and in the added ones (``experiments/bench/notes.md`` links
   ``../../docs/speed.md``).

Any other link leaves this hook as it came, and ``mkdocs build --strict`` fails on a target
that is not a site file.

For the API reference it also lays out the package as it installs (``API_SOURCE``: ``hneuro/``
with ``solvers/`` and ``viz/`` inside it, as symbolic links), since setuptools' ``package-dir``
maps ``hneuro.solvers`` and ``hneuro.viz`` to top-level folders that mkdocstrings' static
analysis of ``hneuro/`` would not find; and it strips the Sphinx roles of the docstrings it
renders (``:class:`X``` → ``X``).
"""

from __future__ import annotations

import os
import posixpath
import re
import shutil
from pathlib import Path
from urllib.parse import unquote, urlsplit, urlunsplit
from xml.etree import ElementTree

from markdown import Markdown
from markdown.extensions import Extension
from markdown.treeprocessors import Treeprocessor
from mkdocs.plugins import event_priority
from mkdocs.structure.files import File, Files, InclusionLevel

MOUNTS = ("experiments",)  # repository folders copied into the site under the same name
SKIP_PARTS = {"__pycache__"}
API_SOURCE = "out/api-source"  # mkdocs.yml's mkdocstrings paths
SUBPACKAGE_DIRS = {"solvers": "solvers", "viz": "viz"}  # pyproject's package-dir, inside hneuro

_state: dict = {"page": None, "uri_of_path": {}}


def _repo_root(config) -> Path:
    return Path(config.config_file_path).resolve().parent


def _site_uri(page_file: File, url: str) -> str | None:
    """``url`` rewritten to the site's place of its target, or None to leave it alone."""
    scheme, netloc, path, query, anchor = urlsplit(url)
    if scheme or netloc or not path or path.startswith(("/", "\\")):
        return None
    real = os.path.normpath(os.path.join(os.path.dirname(page_file.abs_src_path), unquote(path)))
    target = _state["uri_of_path"].get(real)
    if target is None:
        return None
    relative = posixpath.relpath(target, posixpath.dirname(page_file.src_uri) or ".")
    return urlunsplit(("", "", relative, query, anchor))


class _RepoLinks(Treeprocessor):
    def run(self, root: ElementTree.Element) -> None:
        page = _state["page"]
        if page is None or page.abs_src_path is None:
            return
        for element in root.iter():
            key = {"a": "href", "img": "src"}.get(element.tag)
            url = element.get(key) if key else None
            if url:
                new = _site_uri(page, url)
                if new is not None:
                    element.set(key, new)


class RepoLinksExtension(Extension):
    def extendMarkdown(self, md: Markdown) -> None:  # noqa: N802 (Markdown's name)
        # before MkDocs' own link resolution ("relpath", priority 0)
        md.treeprocessors.register(_RepoLinks(md), "hneuro_repo_links", 2)


def _api_source(root: Path) -> None:
    """``API_SOURCE/hneuro``: a link to each entry of ``hneuro/`` and to each mapped folder
    (``__init__.py`` copied)."""
    package = root / API_SOURCE / "hneuro"
    if package.is_symlink() or package.is_file():
        package.unlink()
    package.mkdir(parents=True, exist_ok=True)
    targets = {p.name: p for p in (root / "hneuro").iterdir() if p.name != "__pycache__"}
    targets |= {name: root / folder for name, folder in SUBPACKAGE_DIRS.items()}
    for link in package.iterdir():
        if link.name not in targets and (link.is_symlink() or link.is_file()):
            link.unlink()
    for name, target in targets.items():
        link = package / name
        if name == "__init__.py":
            # a copy: griffe resolves the package's __init__.py and lists the submodules
            # beside the file it resolves to, which for a link would be hneuro/ itself
            if link.is_symlink():
                link.unlink()
            shutil.copyfile(target, link)
        elif not (link.is_symlink() and link.resolve() == target.resolve()):
            if link.is_symlink():
                link.unlink()
            link.symlink_to(target, target_is_directory=target.is_dir())


@event_priority(100)  # before mkdocstrings reads its paths (it globs them when it starts)
def on_config(config):
    config.markdown_extensions.append(RepoLinksExtension())
    _api_source(_repo_root(config))
    return config


def on_files(files: Files, config) -> Files:
    root = _repo_root(config)
    for mount in MOUNTS:
        for path in sorted((root / mount).rglob("*")):
            if path.is_file() and not SKIP_PARTS & set(path.parts):
                rel = path.relative_to(root).as_posix()
                index = rel == f"{mount}/README.md"
                files.append(File(rel, str(root), config.site_dir, config.use_directory_urls,
                                  inclusion=InclusionLevel.INCLUDED if index
                                  else InclusionLevel.NOT_IN_NAV))
    _state["uri_of_path"] = {os.path.normpath(f.abs_src_path): f.src_uri
                             for f in files if f.abs_src_path}
    return files


def on_page_markdown(markdown: str, page, config, files) -> str:
    _state["page"] = page.file
    return markdown


_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|exc|obj):(<code>)~?")


def on_page_content(html: str, page, config, files) -> str:
    return _ROLE.sub(r"\1", html)
