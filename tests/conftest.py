"""Shared fixtures: subjects and their models are built once per test session."""

from __future__ import annotations

import os

import pytest

import hneuro
from hneuro.io.bundled import subject_path

# Compile what is not cached before using it (not in the background, the default for users), so
# a test sees the same functions whatever the cache held; commands run by tests inherit it.
os.environ.setdefault("HNEURO_CODEGEN", "wait")


@pytest.fixture(scope="session")
def example_subject() -> hneuro.Subject:
    return hneuro.load_subject(subject_path("example"))


@pytest.fixture(scope="session")
def small_subject() -> hneuro.Subject:
    return hneuro.load_subject(subject_path("small"))


@pytest.fixture(scope="session")
def example_system(example_subject) -> hneuro.Neuroprosthesis:
    return hneuro.Neuroprosthesis(example_subject)
