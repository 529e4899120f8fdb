"""Reading and validating TOML configuration tables.

A :class:`Table` wraps one TOML table with its file and dotted path so that every accessor can
raise a :class:`~hneuro.io.errors.ConfigError` naming exactly where the problem is. Accessors
consume keys; :meth:`Table.done` then rejects whatever is left (unknown keys are typos, never
ignored; a key the schema lists as :class:`~hneuro.io.settings.Removed` is refused as removed,
with what replaced it, not as a typo). A table that carries a
:class:`~hneuro.io.settings.Schema` reads each key through its declaration (:meth:`Table.get`):
type, range, default and the error messages all come from there.

Old spellings of renamed keys are read with :meth:`Table.get_renamed`, which reports each use as
one notice line (:func:`notice`): on stderr when nothing configured :mod:`logging`, as a warning
record of the ``hneuro.io`` logger otherwise.
"""

from __future__ import annotations

import difflib
import logging
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hneuro.io.errors import ConfigError

if TYPE_CHECKING:
    from hneuro.io.settings import Schema

NOTICES = logging.getLogger("hneuro.io")
# Each (file, old key) is reported once per process: a campaign re-reads its scenario file for
# every controller it builds, and one line per file is what the user needs.
_NOTICED: set[tuple[str, str]] = set()


def notice(file: str | Path, key: str, message: str) -> None:
    """One line about a file that loads but should be edited (an old key spelling).

    Without any logging configuration Python prints a warning record as its bare message on
    stderr, so a CLI user sees exactly ``hneuro: note: FILE: KEY: MESSAGE``.
    """
    if (str(file), key) in _NOTICED:
        return
    _NOTICED.add((str(file), key))
    NOTICES.warning("hneuro: note: %s: %s: %s", file, key, message)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning I/O and syntax errors into :class:`ConfigError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(path, None, "file not found") from None
    except OSError as exc:
        raise ConfigError(path, None, f"cannot read file ({exc.strerror})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, None, f"TOML syntax error: {exc}") from None


def dotted(table: dict, prefix: str = "") -> dict:
    """A TOML table's leaves under dotted names (``{"controller": {"horizon": 20}}`` →
    ``{"controller.horizon": 20}``)."""
    out: dict = {}
    for k, v in table.items():
        if isinstance(v, dict):
            out |= dotted(v, f"{prefix}{k}.")
        else:
            out[f"{prefix}{k}"] = v
    return out


def fmt(x: float) -> str:
    """A bound or default as written: whole numbers in full (10000000, not 1e+07)."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


@dataclass(frozen=True)
class Bounds:
    """The allowed interval of a number (``None``: unbounded on that side).

    ``text`` is what ``hneuro schema`` shows, ``phrase`` what an error message says; both are
    written from the same four fields so they cannot disagree with the check in ``contains``.
    """

    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False
    open_hi: bool = False

    def contains(self, x: float) -> bool:
        if self.lo is not None and (x <= self.lo if self.open_lo else x < self.lo):
            return False
        return not (self.hi is not None and (x >= self.hi if self.open_hi else x > self.hi))

    def text(self) -> str:
        lo, hi = self.lo, self.hi
        if lo is None and hi is None:
            return "any"
        if hi is None:
            return f"{'>' if self.open_lo else '≥'} {fmt(lo)}"
        if lo is None:
            return f"{'<' if self.open_hi else '≤'} {fmt(hi)}"
        return f"{'(' if self.open_lo else '['}{fmt(lo)}, {fmt(hi)}{')' if self.open_hi else ']'}"

    def phrase(self) -> str:
        """``must …`` completed: ``be positive``, ``be at least 1``, ``lie in [0, 1]``."""
        lo, hi = self.lo, self.hi
        if hi is None and lo == 0:
            return "be positive" if self.open_lo else "be non-negative"
        if hi is None:
            return f"be {'greater than' if self.open_lo else 'at least'} {fmt(lo)}"
        if lo is None:
            return f"be {'less than' if self.open_hi else 'at most'} {fmt(hi)}"
        return f"lie in {self.text()}"


POSITIVE = Bounds(0.0, None, open_lo=True)
NONNEG = Bounds(0.0, None)


def schema_key(key: str) -> str:
    """The declared key of a dotted key inside an array of tables: ``walk.obstacles[2].steps``
    is declared once, as ``walk.obstacles.steps``."""
    return re.sub(r"\[\d+\]", "", key)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


class Table:
    """One TOML table being read: values are taken out with typed, checked accessors."""

    def __init__(self, data: Any, file: str | Path, path: str = "",
                 schema: Schema | None = None):
        if not isinstance(data, dict):
            raise ConfigError(file, path or None, f"must be a table, got {type(data).__name__}")
        self._data = dict(data)
        self.file = Path(file) if file is not None else None  # None: built in code
        self.path = path
        self.schema = schema

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def has(self, name: str) -> bool:
        return name in self._data

    def error(self, name: str | None, problem: str) -> ConfigError:
        return ConfigError(self.file, self.key(name) if name else (self.path or None), problem)

    def sub(self, name: str) -> Table:
        """The sub-table ``name`` (an empty one when absent), read with the same schema."""
        return Table(self._data.pop(name, {}), self.file, self.key(name), self.schema)

    # ------------------------------------------------------------------ through the schema
    def get(self, name: str, *, required: bool | None = None) -> Any:
        """The value of key ``name`` as its declaration reads it (its default when absent).

        ``required`` overrides the declaration for keys required only in some files (a
        subject's height unless it gives ``[model]``).
        """
        if self.schema is None:
            raise TypeError(f"table {self.path or '<root>'} has no schema to read {name!r} by")
        return self.schema[schema_key(self.key(name))].read(self, name, required=required)

    def get_renamed(self, name: str) -> tuple[Any, bool]:
        """``(value, old)`` of a renamed key: read under its new ``name`` or, with a notice,
        under its old spelling (``old`` True: the value is in the old key's units, which the
        caller converts). Giving both spellings is an error."""
        ren = self.schema.renamed_to(schema_key(self.key(name)))
        old_name = ren.old.key.rpartition(".")[2]
        if not self.has(old_name):
            return self.get(name), False
        if self.has(name):
            raise self.error(old_name, f"old spelling of {ren.new}, which is also given; keep "
                             f"only {name}")
        notice(self.file, ren.old.key, f"old spelling, read as {ren.new} ({ren.how}); rename it")
        return ren.old.read(self, old_name), True

    # ------------------------------------------------------------------ typed accessors
    def _take(self, name: str, required: bool) -> tuple[bool, Any]:
        if name not in self._data:
            if required:
                raise self.error(name, "required key is missing")
            return False, None
        return True, self._data.pop(name)

    def _finite(self, name: str, value: Any, what: str = "") -> float:
        if not _is_number(value):
            raise self.error(name, f"{what}must be a number, got {type(value).__name__} "
                             f"{value!r}")
        if not math.isfinite(value):
            raise self.error(name, f"{what}must be finite, got {value}")
        return float(value)

    def _within(self, name: str, value: float, bounds: Bounds | None, what: str = "") -> None:
        if bounds is not None and not bounds.contains(value):
            raise self.error(name, f"{what}must {bounds.phrase()}, got {value:g}")

    def number(self, name: str, default: float | None = None, *, bounds: Bounds | None = None,
               required: bool = False) -> float | None:
        """A finite real number within ``bounds``."""
        found, value = self._take(name, required)
        if not found:
            return default
        value = self._finite(name, value)
        self._within(name, value, bounds)
        return value

    def integer(self, name: str, default: int | None = None, *, bounds: Bounds | None = None,
                required: bool = False) -> int | None:
        found, value = self._take(name, required)
        if not found:
            return default
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {value!r}")
        self._within(name, value, bounds)
        return value

    def boolean(self, name: str, default: bool | None = None) -> bool | None:
        found, value = self._take(name, False)
        if not found:
            return default
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {value!r}")
        return value

    def string(
        self, name: str, default: str | None = None, *, choices: tuple[str, ...] | None = None,
        required: bool = False,
    ) -> str | None:
        found, value = self._take(name, required)
        if not found:
            return default
        if not isinstance(value, str) or not value.strip():
            raise self.error(name, f"must be a non-empty string, got {value!r}")
        if choices and value not in choices:
            raise self.error(name, f"must be one of {', '.join(choices)}; got {value!r}")
        return value

    def choice_or_number(self, name: str, default: str | float | None, *,
                         choices: tuple[str, ...], bounds: Bounds | None = None
                         ) -> str | float | None:
        """One of ``choices`` (a string) or a finite number within ``bounds``."""
        found, value = self._take(name, False)
        if not found:
            return default
        if isinstance(value, str):
            if value not in choices:
                raise self.error(name, f"must be one of {', '.join(choices)} or a number; "
                                 f"got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(name, f"must be one of {', '.join(choices)} or a number; "
                             f"got {value!r}")
        value = self._finite(name, value)
        self._within(name, value, bounds)
        return value

    def vector(self, name: str, default: tuple[float, ...] | None, length: int, *,
               bounds: Bounds | None = None, choices: tuple[float, ...] = (),
               required: bool = False) -> tuple[float, ...] | None:
        """A list of ``length`` finite numbers, each within ``bounds`` (or one of ``choices``)."""
        found, value = self._take(name, required)
        if not found:
            return default
        if not isinstance(value, list) or len(value) != length:
            raise self.error(name, f"must be a list of {length} numbers, got {value!r}")
        out = tuple(self._finite(name, x, f"element {i} ") for i, x in enumerate(value))
        for i, x in enumerate(out):
            self._within(name, x, bounds, f"element {i} ")
        if choices and any(x not in choices for x in out):
            allowed = " or ".join(f"{c:g}" for c in choices)
            raise self.error(name, f"each element must be {allowed}, got {list(value)}")
        return out

    def strings(self, name: str, length: int, required: bool = False) -> tuple[str, ...] | None:
        found, value = self._take(name, required)
        if not found:
            return None
        if (
            not isinstance(value, list)
            or len(value) != length
            or not all(isinstance(v, str) and v for v in value)
        ):
            raise self.error(name, f"must be a list of {length} names, got {value!r}")
        return tuple(value)

    def paths(self, name: str, required: bool = False) -> tuple[str, ...] | None:
        """A non-empty list of path strings (resolved by the caller)."""
        found, value = self._take(name, required)
        if not found:
            return None
        if not isinstance(value, list) or not value or not all(
                isinstance(v, str) and v.strip() for v in value):
            raise self.error(name, f"must be a non-empty list of paths, got {value!r}")
        return tuple(value)

    def rows(self, name: str, default: tuple[tuple[float, ...], ...] | None, width: int,
             min_rows: int = 2) -> tuple[tuple[float, ...], ...] | None:
        """A list of at least ``min_rows`` rows of ``width`` finite numbers."""
        found, value = self._take(name, False)
        if not found:
            return default
        ok = (isinstance(value, list) and len(value) >= min_rows
              and all(isinstance(r, list) and len(r) == width
                      and all(_is_number(x) and math.isfinite(x) for x in r) for r in value))
        if not ok:
            raise self.error(name, f"must be at least {min_rows} rows of {width} finite "
                             f"numbers, got {value!r}")
        return tuple(tuple(float(x) for x in r) for r in value)

    def range(self, name: str, default: tuple[float, float] | None, *,
              bounds: Bounds | None = None, required: bool = False
              ) -> tuple[float, float] | None:
        """``[low, high]`` (or one number: a fixed value), both within ``bounds``."""
        found, raw = self._take(name, required)
        if not found:
            return default
        values = [raw] if _is_number(raw) else raw
        if (not isinstance(values, list) or len(values) not in (1, 2)
                or not all(_is_number(v) for v in values)):
            raise self.error(name, f"must be a number or a range [low, high], got {raw!r}")
        low, high = float(values[0]), float(values[-1])
        if not (math.isfinite(low) and math.isfinite(high)):
            raise self.error(name, f"must be finite, got {raw!r}")
        if low > high:
            raise self.error(name, f"range is reversed: low {low:g} > high {high:g}")
        if bounds is not None and not (bounds.contains(low) and bounds.contains(high)):
            raise self.error(name, f"must {bounds.phrase()}, got [{low:g}, {high:g}]")
        return low, high

    def subset(self, name: str, default: tuple, choices: tuple) -> tuple:
        """A non-empty list of distinct values out of ``choices`` (no 1 for true)."""
        found, raw = self._take(name, False)
        if not found:
            return default
        if not isinstance(raw, list) or not raw:
            raise self.error(name, f"must be a non-empty list, got {raw!r}")
        for v in raw:
            # `type(v) is` keeps 1 from passing as true (1 == True in Python)
            if not any(v == c and type(v) is type(c) for c in choices):
                raise self.error(name, f"unknown variant {v!r}; choose from "
                                 f"{', '.join(map(str, choices))}")
        if len(set(raw)) != len(raw):
            raise self.error(name, f"lists a value twice: {raw!r}")
        return tuple(raw)

    def numbers(self, name: str, default: tuple | None, *, bounds: Bounds | None = None,
                integer: bool = False) -> tuple | None:
        """A non-empty list of distinct finite numbers (integers if ``integer``), each within
        ``bounds``."""
        found, raw = self._take(name, False)
        if not found:
            return default
        if not isinstance(raw, list) or not raw:
            raise self.error(name, f"must be a non-empty list of numbers, got {raw!r}")
        for i, v in enumerate(raw):
            if integer and (isinstance(v, bool) or not isinstance(v, int)):
                raise self.error(name, f"element {i} must be an integer, got {v!r}")
            self._within(name, self._finite(name, v, f"element {i} "), bounds, f"element {i} ")
        if len(set(raw)) != len(raw):
            raise self.error(name, f"lists a value twice: {raw!r}")
        return tuple(raw)

    def names(self) -> list[str]:
        """The keys not yet taken out."""
        return list(self._data)

    def raw(self, name: str):
        """Take a value out unchecked (for structured values the caller validates)."""
        return self._data.pop(name)

    def done(self) -> None:
        """Reject unknown keys (typos must not be silently ignored) and removed ones (a value
        that changes nothing any more must not look as if it did)."""
        for name in self._data:
            gone = (self.schema.removal(schema_key(self.key(name))) if self.schema is not None
                    else None)
            if gone is not None:
                raise self.error(name, gone.problem)
            known = (self.schema.children(schema_key(self.path)) if self.schema is not None
                     else [])
            close = difflib.get_close_matches(name, known, n=1)
            raise self.error(name, "unknown key" + (f" (did you mean {close[0]}?)" if close
                                                    else ""))
