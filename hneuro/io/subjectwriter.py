"""A subject as a subject file: the text :func:`hneuro.io.subject.load_subject` reads back.

Every number is written in full (``repr``: reading it gives the same float), every table the
subject has — ``[subject]``, ``[segments.<segment>]`` (template only), ``[exoskeleton]``,
``[muscles.<muscle>]``, ``[passive]`` and ``[model]`` with its URDF path relative to the file
written —, so the file does not depend on the defaults of the version that reads it.
"""

from __future__ import annotations

import json
import os
from dataclasses import fields
from pathlib import Path

from hneuro.io.names import FES_MUSCLES, SEGMENTS
from hneuro.io.subject import Exoskeleton, MuscleParams, Passive, Subject


def _value(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, str):
        return json.dumps(x, ensure_ascii=False)  # a TOML basic string
    if isinstance(x, tuple | list):
        return "[" + ", ".join(_value(v) for v in x) + "]"
    return repr(float(x))


def subject_toml(subject: Subject, header: str = "", path: str | Path | None = None) -> str:
    """The subject file of ``subject``; ``header`` lines become comments at its top; ``path``
    (where it will be written) makes a ``[model]`` URDF path relative to it (else absolute)."""
    lines = [f"# {ln}".rstrip() for ln in header.splitlines()] if header else []
    if lines:
        lines.append("")
    lines.append("[subject]")
    lines.append(f"name = {_value(subject.name)}")
    if subject.height_m is not None:
        lines.append(f"height_m = {_value(subject.height_m)}")
    if subject.mass_kg is not None:
        lines.append(f"mass_kg = {_value(subject.mass_kg)}")
    if subject.model is None:
        for seg in SEGMENTS:
            s = subject.segments[seg]
            lines += ["", f"[segments.{seg}]", f"length_m = {_value(s.length_m)}",
                      f"mass_kg = {_value(s.mass_kg)}"]
    lines += ["", "[exoskeleton]"]
    lines += [f"{f.name} = {_value(getattr(subject.exoskeleton, f.name))}"
              for f in fields(Exoskeleton)]
    for g in FES_MUSCLES:
        lines += ["", f"[muscles.{g}]"]
        lines += [f"{f.name} = {_value(getattr(subject.muscles[g], f.name))}"
                  for f in fields(MuscleParams)]
    lines += ["", "[passive]"]
    lines += [f"{f.name} = {_value(getattr(subject.passive, f.name))}" for f in fields(Passive)]
    m = subject.model
    if m is not None:
        urdf = Path(m.urdf).resolve()
        if path is not None:
            urdf_text = Path(os.path.relpath(urdf, Path(path).resolve().parent)).as_posix()
        else:
            urdf_text = urdf.as_posix()
        lines += ["", "[model]", f"urdf = {_value(urdf_text)}",
                  f"joints = {_value(list(m.joints))}",
                  f"endpoint_frame = {_value(m.endpoint_frame)}",
                  f"endpoint_offset_m = {_value(list(m.endpoint_offset_m))}",
                  f"forward_axis = {_value(m.forward_axis)}",
                  f"up_axis = {_value(m.up_axis)}",
                  f"joint_signs = {_value(list(m.joint_signs))}"]
    return "\n".join(lines) + "\n"
