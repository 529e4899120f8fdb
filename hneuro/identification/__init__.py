"""Identification: a subject's numbers from a calibration recording (``hneuro identify``).

:func:`identify` takes the prior subject and a :class:`~hneuro.io.recording.Recording` and
returns an :class:`Identification`; :func:`write_identification` writes its ``subject.toml``
and ``identification.json``. Imports hneuro.io and hneuro.model only.
"""

from hneuro.identification.core import (
    Estimate,
    Identification,
    identification_text,
    identify,
    write_identification,
)

__all__ = ["Estimate", "Identification", "identification_text", "identify",
           "write_identification"]
