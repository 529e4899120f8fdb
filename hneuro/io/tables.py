"""Reading and validating TOML configuration tables.

A :class:`Table` wraps one TOML table with its file and dotted path so that every accessor can
raise a :class:`~hneuro.io.errors.ConfigError` naming exactly where the problem is. Accessors
consume keys; :meth:`Table.done` then rejects whatever is left (unknown keys are typos, never
ignored).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from hneuro.io.errors import ConfigError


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


class Table:
    """One TOML table being read: values are taken out with typed, checked accessors."""

    def __init__(self, data: Any, file: str | Path, path: str = ""):
        if not isinstance(data, dict):
            raise ConfigError(file, path or None, f"must be a table, got {type(data).__name__}")
        self._data = dict(data)
        self.file = Path(file)
        self.path = path

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def has(self, name: str) -> bool:
        return name in self._data

    def error(self, name: str | None, problem: str) -> ConfigError:
        return ConfigError(self.file, self.key(name) if name else (self.path or None), problem)

    def sub(self, name: str) -> Table:
        """The sub-table ``name`` (an empty one when absent)."""
        return Table(self._data.pop(name, {}), self.file, self.key(name))

    def number(
        self,
        name: str,
        default: float | None = None,
        *,
        positive: bool = False,
        nonneg: bool = False,
        lo: float | None = None,
        hi: float | None = None,
        required: bool = False,
    ) -> float | None:
        """A finite real number, optionally positive or within [lo, hi]."""
        if name not in self._data:
            if required:
                raise self.error(name, "required key is missing")
            return default
        value = self._data.pop(name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(name, f"must be a number, got {type(value).__name__} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, f"must be finite, got {value}")
        if positive and value <= 0:
            raise self.error(name, f"must be positive, got {value:g}")
        if nonneg and value < 0:
            raise self.error(name, f"must be non-negative, got {value:g}")
        if lo is not None and value < lo or hi is not None and value > hi:
            raise self.error(name, f"must lie in [{lo:g}, {hi:g}], got {value:g}")
        return value

    def integer(self, name: str, default: int, *, lo: int = 0, hi: int | None = None) -> int:
        if name not in self._data:
            return default
        value = self._data.pop(name)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {value!r}")
        if value < lo or (hi is not None and value > hi):
            bound = f"[{lo}, {hi}]" if hi is not None else f">= {lo}"
            raise self.error(name, f"must be {bound}, got {value}")
        return value

    def boolean(self, name: str, default: bool) -> bool:
        if name not in self._data:
            return default
        value = self._data.pop(name)
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {value!r}")
        return value

    def string(
        self, name: str, default: str | None = None, *, choices: tuple[str, ...] | None = None,
        required: bool = False,
    ) -> str | None:
        if name not in self._data:
            if required:
                raise self.error(name, "required key is missing")
            return default
        value = self._data.pop(name)
        if not isinstance(value, str) or not value.strip():
            raise self.error(name, f"must be a non-empty string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.error(name, f"must be one of {', '.join(choices)}; got {value!r}")
        return value

    def vector(
        self, name: str, default: tuple[float, ...] | None, length: int, *, positive: bool = False
    ) -> tuple[float, ...] | None:
        """A list of ``length`` finite numbers."""
        if name not in self._data:
            return default
        value = self._data.pop(name)
        if not isinstance(value, list) or len(value) != length:
            raise self.error(name, f"must be a list of {length} numbers, got {value!r}")
        out = []
        for i, item in enumerate(value):
            if isinstance(item, bool) or not isinstance(item, int | float):
                raise self.error(name, f"element {i} must be a number, got {item!r}")
            if not math.isfinite(item):
                raise self.error(name, f"element {i} must be finite, got {item}")
            if positive and item <= 0:
                raise self.error(name, f"element {i} must be positive, got {item}")
            out.append(float(item))
        return tuple(out)

    def strings(self, name: str, length: int, required: bool = False) -> tuple[str, ...] | None:
        if name not in self._data:
            if required:
                raise self.error(name, "required key is missing")
            return None
        value = self._data.pop(name)
        if (
            not isinstance(value, list)
            or len(value) != length
            or not all(isinstance(v, str) and v for v in value)
        ):
            raise self.error(name, f"must be a list of {length} names, got {value!r}")
        return tuple(value)

    def raw(self, name: str):
        """Take a value out unchecked (for structured values the caller validates)."""
        return self._data.pop(name)

    def done(self) -> None:
        """Reject unknown keys (typos must not be silently ignored)."""
        for name in self._data:
            raise self.error(name, "unknown key")
