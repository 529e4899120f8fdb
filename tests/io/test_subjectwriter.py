"""subject_toml writes what load_subject reads back to an equal subject."""

from __future__ import annotations

import dataclasses

from hneuro.io.bundled import subject_path
from hneuro.io.subject import load_subject
from hneuro.io.subjectwriter import subject_toml
from tests.conftest import model_subject_toml


def _round_trip(subject, tmp_path):
    path = tmp_path / "out" / "subject.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(subject_toml(subject, "a header\nsecond line", path=path))
    back = load_subject(path)
    return back, path


def test_template_subject(tmp_path):
    for name in ("example", "small", "fatigue_prone"):
        subj = load_subject(subject_path(name))
        odd = dataclasses.replace(subj, name='odd "name" é', segments={
            **subj.segments, "thigh": dataclasses.replace(subj.segments["thigh"],
                                                          mass_kg=1 / 3)})
        back, path = _round_trip(odd, tmp_path)
        assert dataclasses.replace(back, file=None) == dataclasses.replace(odd, file=None)
        assert path.read_text().startswith("# a header\n# second line\n")


def test_model_subject(tmp_path):
    """A [model] subject written elsewhere reads back equal: its URDF path still resolves."""
    (tmp_path / "in").mkdir()
    subj = load_subject(model_subject_toml(tmp_path / "in" / "model.toml",
                                           "[exoskeleton]\nshank_mass_kg = 2.0\n"))
    back, path = _round_trip(subj, tmp_path)
    assert dataclasses.replace(back, file=None) == dataclasses.replace(subj, file=None)
    assert "[model]" in path.read_text() and "shank_mass_kg = 2.0" in path.read_text()
