"""The rigid body and passive scale from the motors block of a synthetic person."""

from __future__ import annotations

import pytest

from hneuro.identification.rigid import segment_inertia
from hneuro.io.names import SEGMENTS


def test_masses_and_passive_scale(full_identification, truth):
    ident = full_identification
    for seg in SEGMENTS:
        e = ident.estimate(f"segments.{seg}.mass_kg")
        true = truth.segments[seg].mass_kg
        assert e.identifiable
        assert e.estimate == pytest.approx(true, rel=0.10)
        assert abs(e.estimate - true) <= 2 * e.std_error, (seg, e)
        assert ident.subject.segments[seg].mass_kg == e.estimate
        link = ident.estimate(f"links.{seg}.mass_kg")
        assert link.estimate == pytest.approx(e.estimate + truth.exoskeleton.mass_of(seg))
    e = ident.estimate("passive.scale")
    assert e.estimate == pytest.approx(truth.passive.scale, rel=0.05)
    assert abs(e.estimate - truth.passive.scale) <= 2 * e.std_error
    assert ident.subject.passive.scale == e.estimate


def test_inertias_reported(full_identification, truth):
    for seg in SEGMENTS:
        e = full_identification.estimate(f"segments.{seg}.inertia_kgm2")
        assert e.estimate == pytest.approx(segment_inertia(truth, seg), rel=0.15)
        assert "not a subject-file key" in e.note


def test_rigid_stage_is_fast(full_identification):
    assert full_identification.timings["rigid_s"] < 5.0
