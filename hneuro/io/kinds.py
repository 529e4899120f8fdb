"""Which kind of configuration file a TOML table is: subject, scenario, campaign, session or
calibration protocol.

A file given where another kind belongs (a subject file as ``--scenario``) would otherwise be
reported by its first table, ``subject: unknown key``, which reads as a typo in a scenario. Each
loader asks :func:`check_kind` first, so the command line and the Python API both say what the
file is instead. A kind is told by the top-level names only that kind's schema
(:data:`hneuro.io.settings.SCHEMAS`) declares — ``[subject]``, ``[controller]``, ``trials``,
``[walk]``, ``[protocol]`` —, never by the tables two kinds share (``[obstacle]`` is in
scenarios and campaigns): a file that uses none of the own names, or those of two kinds, is left
to the loader's own key-by-key messages.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

from hneuro.io.errors import ConfigError
from hneuro.io.settings import SCHEMAS


class WrongKind(ConfigError):
    """A file of another kind than the loader reads: ``kind`` is what it is, ``expected``
    what was asked for. Its message leads with the file: ``FILE is a subject file, not a
    scenario (see `hneuro schema subject`)``."""

    def __init__(self, file: str | Path, kind: str, expected: str):
        super().__init__(file, None, f"is a {kind} file, not a {expected} (see `hneuro schema "
                                     f"{kind}`)")
        self.kind = kind
        self.expected = expected
        self.args = (f"{self.file} {self.problem}",)  # "FILE is a …", not "FILE: is a …"


@cache
def own_names() -> dict[str, frozenset[str]]:
    """kind → the top-level keys and tables that no other kind's schema declares."""
    top = {name: set(schema.children("")) for name, schema in SCHEMAS.items()}
    return {name: frozenset(names - set().union(*(v for k, v in top.items() if k != name)))
            for name, names in top.items()}


def kind_of(data: Mapping[str, Any]) -> str | None:
    """The one kind whose own top-level names ``data`` uses; None when it uses none, or those
    of more than one kind (a mixed file, or one made of shared tables only)."""
    found = [kind for kind, names in own_names().items() if names & set(data)]
    return found[0] if len(found) == 1 else None


def check_kind(data: Mapping[str, Any], file: str | Path, expected: str) -> None:
    """Raise :class:`WrongKind` if the TOML ``data`` of ``file`` is plainly another kind of
    file than ``expected`` (one of :data:`~hneuro.io.settings.SCHEMAS`)."""
    if expected not in SCHEMAS:
        raise ValueError(f"unknown kind {expected!r}; choose from {', '.join(SCHEMAS)}")
    kind = kind_of(data)
    if kind is not None and kind != expected:
        raise WrongKind(file, kind, expected)
