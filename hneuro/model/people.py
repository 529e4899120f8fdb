"""The people a plant simulates: a subject changed by a mismatch, and its system, kept.

A closed loop's plant is the controller's subject, or another person — the subject (or a given
plant subject) with a scenario's ``[mismatch]`` factors applied
(:func:`~hneuro.io.mismatch.mismatched_subject`). Building that person's system (its URDF, its own
Pinocchio model) takes ~65 ms, so :class:`People` keeps the last few by their factors: a campaign
worker's variants of one trial share one.
"""

from __future__ import annotations

from collections import OrderedDict

from hneuro.io.mismatch import Mismatch, mismatched_subject
from hneuro.io.subject import Subject
from hneuro.model.system import Neuroprosthesis

CACHE_SIZE = 4  # systems kept


class People:
    """Plant systems for ``base`` (the person before any mismatch) beside the controller's
    ``system``: :meth:`of` a mismatch gives the person and the system to simulate."""

    def __init__(self, system: Neuroprosthesis, base: Subject):
        self.system, self.base = system, base
        self._systems: OrderedDict[tuple, Neuroprosthesis] = OrderedDict()

    def of(self, mismatch: Mismatch) -> tuple[Subject, Neuroprosthesis]:
        """The person ``base × mismatch`` and their system: the controller's own when the
        person is its subject (the run is then bit for bit the same as without a plant of its
        own), else built once and kept."""
        person = mismatched_subject(self.base, mismatch)
        if person == self.system.subject:
            return person, self.system
        key = tuple(mismatch.flat().items())
        if key in self._systems:
            self._systems.move_to_end(key)
        else:
            self._systems[key] = Neuroprosthesis(person)
            while len(self._systems) > CACHE_SIZE:
                self._systems.popitem(last=False)
        return person, self._systems[key]
