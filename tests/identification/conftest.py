"""Synthetic recordings, simulated once per test session (the plant is the slow part)."""

from __future__ import annotations

import pytest

from hneuro.io.bundled import subject_path
from hneuro.io.subject import load_subject
from tests.identification import synthetic as sy


@pytest.fixture(scope="session")
def prior():
    return load_subject(subject_path("example"))


@pytest.fixture(scope="session")
def truth(prior):
    return sy.person(prior)


@pytest.fixture(scope="session")
def full_recording(truth):
    """Motors 30 s, stimulation 24 s, fatigue 60 s, 30 ms FES delay."""
    return sy.simulate(truth, motors_s=30, stimulation_s=24, fatigue_s=60, fes_delay_s=0.03)


@pytest.fixture(scope="session")
def full_identification(prior, full_recording):
    from hneuro.identification import identify

    return identify(prior, full_recording)
