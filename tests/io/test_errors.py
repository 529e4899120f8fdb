"""ConfigError: one line naming file, key and problem, also after crossing a process."""

from __future__ import annotations

import pickle

from hneuro.io.errors import ConfigError


def test_a_config_error_survives_pickling_as_raised():
    err = ConfigError("cal/recording.json", "blocks[2].excites", "no information")
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is ConfigError
    assert (back.file, back.key, back.problem, str(back)) == (err.file, err.key, err.problem,
                                                            str(err))
