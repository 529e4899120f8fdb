"""JSON records: frozen dataclasses that read and write themselves, driven by their type hints.

:class:`Record` is the codec ``summary.json`` and ``session.json`` are declared with: the JSON key
of each entry is its field's name, in field order, so a dataclass is the one declaration of its
file's keys. Reading checks every key and type and raises :class:`~hneuro.io.errors.ConfigError`
naming the file and the dotted key. Generic: it knows nothing of runs or legs (the standard
library and numpy's scalar types only).
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from collections.abc import Mapping
from dataclasses import field
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np

from hneuro.io.errors import ConfigError

__all__ = ["OMIT_IF_NONE", "Record", "keys_field"]


def keys_field(names: tuple[str, ...]) -> Any:
    """A dict field whose keys are exactly ``names``."""
    return field(metadata={"keys": names})


OMIT_IF_NONE = {"omit_if_none": True}  # written only when there is a value (RTI's timings)


class Record:
    """JSON (de)serialization of a frozen dataclass, driven by its type hints.

    The JSON key of each entry is its field's name, in field order, so a subclass
    is the one declaration of its file's keys (``file_name``)."""

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: a dict of str, numbers, bools, None, lists and dicts."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None and f.metadata.get("omit_if_none"):
                continue
            out[f.name] = _encode(v)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, file: str | Path = "",
                  key: str = "") -> Self:
        """Parse the JSON form, checking every key and type; raises :class:`ConfigError`
        naming ``file`` (default: the record's file name) and the dotted key for a missing,
        unknown or mistyped entry."""
        file = file or cls.file_name
        if not isinstance(data, Mapping):
            raise ConfigError(file, key or None, "must be a JSON object")
        hints = typing.get_type_hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(fields))
        if unknown:
            raise ConfigError(file, key or None, f"unknown keys: {', '.join(unknown)}")
        values = {}
        for name, f in fields.items():
            dotted = f"{key}.{name}" if key else name
            if name not in data:
                if f.metadata.get("omit_if_none"):
                    values[name] = None
                    continue
                raise ConfigError(file, dotted, "missing")
            values[name] = _decode(hints[name], data[name], file, dotted, f.metadata)
        out = cls(**values)
        out._check(file, key)
        return out

    def _check(self, file: str | Path, key: str) -> None:
        """Checks beyond the types (none by default); raises :class:`ConfigError`."""

    # A record that is a whole file (summary.json, session.json) names it here.
    file_name: ClassVar[str] = ""

    def to_json(self) -> str:
        """The text of the record's file (indented, one trailing newline)."""
        return json.dumps(self.to_dict(), indent=2) + "\n"

    @classmethod
    def from_json(cls, text: str, *, file: str | Path | None = None) -> Self:
        """Parse the text of the record's file; :class:`ConfigError` names ``file`` (default
        the file's name)."""
        file = file or cls.file_name
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(file, None, f"not valid JSON: {exc}") from None
        return cls.from_dict(data, file=file)


def _encode(v: Any) -> Any:
    if isinstance(v, Record):
        return v.to_dict()
    if isinstance(v, tuple | list):
        return [_encode(x) for x in v]
    if isinstance(v, dict):
        return {k: _encode(x) for k, x in v.items()}
    return v


def _decode(tp: Any, v: Any, file: str | Path, key: str, meta: Mapping[str, Any]) -> Any:
    if tp is Any:  # a value as the user's file wrote it (settings): any JSON value
        return v
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (types.UnionType, typing.Union):  # X | None
        if v is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _decode(inner, v, file, key, meta)
    if isinstance(tp, type) and issubclass(tp, Record):
        return tp.from_dict(v, file=file, key=key)
    if origin is tuple:
        if not isinstance(v, list | tuple) or len(v) != len(args):
            raise ConfigError(file, key, f"must be a list of {len(args)} numbers")
        return tuple(_decode(a, x, file, f"{key}[{i}]", {}) for i, (a, x) in
                     enumerate(zip(args, v, strict=True)))
    if origin is dict:
        if not isinstance(v, Mapping):
            raise ConfigError(file, key, "must be a JSON object")
        names = meta.get("keys")
        if names is not None and set(v) != set(names):
            raise ConfigError(file, key, f"must have the keys {', '.join(names)}")
        return {str(k): _decode(args[1], x, file, f"{key}.{k}", {}) for k, x in v.items()}
    return _scalar(tp, v, file, key)


def _scalar(tp: type, v: Any, file: str | Path, key: str) -> Any:
    is_bool = isinstance(v, bool | np.bool_)
    if tp is bool and is_bool:
        return bool(v)
    if tp is int and not is_bool and isinstance(v, int | np.integer):
        return int(v)
    if tp is float and not is_bool and isinstance(v, int | float | np.integer | np.floating):
        return float(v)
    if tp is str and isinstance(v, str):
        return v
    article = "an" if tp.__name__[0] in "aeiou" else "a"
    raise ConfigError(file, key, f"must be {article} {tp.__name__}, not {v!r}")
