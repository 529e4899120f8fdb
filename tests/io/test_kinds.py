"""A file of the wrong kind says which kind it is, through the Python API as through the CLI;
a file that is plainly no kind keeps the loader's key-by-key message."""

from __future__ import annotations

import pytest

from hneuro.campaign.spec import load_campaign
from hneuro.io.bundled import bundled
from hneuro.io.errors import ConfigError
from hneuro.io.kinds import WrongKind, kind_of, own_names
from hneuro.io.protocol import load_protocol
from hneuro.io.scenario import load_scenario
from hneuro.io.session import load_session
from hneuro.io.settings import SCHEMAS
from hneuro.io.subject import load_subject

LOADERS = {"subject": load_subject, "scenario": load_scenario, "campaign": load_campaign,
           "session": load_session, "calibration": load_protocol}
WRONG = [(b, expected) for b in bundled() for expected in LOADERS if expected != b.kind]


def test_every_bundled_file_is_told_its_own_kind():
    import tomllib

    for b in bundled():
        assert kind_of(tomllib.loads(b.path.read_text())) == b.kind, b.path


@pytest.mark.parametrize("b, expected", WRONG,
                         ids=[f"{b.kind}:{b.name}-as-{e}" for b, e in WRONG])
def test_a_bundled_file_given_as_another_kind_says_what_it_is(b, expected):
    with pytest.raises(WrongKind) as err:
        LOADERS[expected](b.path)
    assert str(err.value) == (f"{b.path} is a {b.kind} file, not a {expected} (see `hneuro "
                              f"schema {b.kind}`)")
    assert (err.value.kind, err.value.expected, err.value.file) == (b.kind, expected,
                                                                    str(b.path))
    assert isinstance(err.value, ConfigError)  # the CLI's one line, exit status 2


def test_own_names_belong_to_one_schema_only():
    for kind, names in own_names().items():
        assert names, kind  # every kind can be told
        for other, schema in SCHEMAS.items():
            if other != kind:
                assert not names & set(schema.children("")), (kind, other)
    assert "obstacle" not in set().union(*own_names().values())  # scenario and campaign share it


@pytest.mark.parametrize("text, loader, key", [
    # a typo'd table: no kind's own name, so the unknown-key message and its suggestion
    ("[controler]\nhorizon = 10\n", load_scenario, "controler"),
    # tables two kinds share only: the campaign loader's own message
    ("[obstacle]\nradius_m = 0.05\n", load_campaign, "trials"),
    # two kinds' own names in one file: which one was meant is unclear
    ("[subject]\nheight_m = 1.7\nmass_kg = 70\n[controller]\nhorizon = 10\n", load_scenario,
     "subject"),
])
def test_a_file_of_no_clear_kind_keeps_the_key_message(tmp_path, text, loader, key):
    path = tmp_path / "f.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        loader(path)
    assert not isinstance(err.value, WrongKind)
    assert err.value.key == key and str(err.value).startswith(f"{path}: {key}: ")


def test_an_own_name_among_typos_is_enough(tmp_path):
    """A subject file with a misspelt table, given as a scenario, is still a subject file."""
    path = tmp_path / "alice.toml"
    path.write_text("[subject]\nheight_m = 1.7\nmass_kg = 70\n[segmnts.thigh]\nlength_m = 0.4\n")
    with pytest.raises(WrongKind, match="is a subject file, not a scenario"):
        load_scenario(path)
