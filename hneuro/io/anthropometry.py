"""Segment anthropometry from body height H [m] and mass M [kg].

Winter, *Biomechanics and Motor Control of Human Movement*, Table 4.1: mass and length as
fractions of M and H, centre of mass from the proximal joint and radius of gyration about the COM
as fractions of the segment length. Foot geometry around the ankle is an estimate
(docs/parameters.md): the toe sits 0.11 H forward of and 0.039 H (ankle height) below the ankle.
"""

from __future__ import annotations

# segment: (mass / M, length / H, COM from proximal / length, radius of gyration / length)
WINTER = {
    "thigh": (0.100, 0.245, 0.433, 0.323),
    "shank": (0.0465, 0.246, 0.433, 0.302),
    "foot": (0.0145, 0.152, 0.50, 0.475),
}
ANKLE_HEIGHT_FRACTION = 0.039  # of H, Winter
TOE_FORWARD_FRACTION_OF_FOOT = 0.11 / 0.152  # toe ahead of the ankle, share of heel-to-toe length


def segment_defaults(segment: str, height_m: float, mass_kg: float) -> tuple[float, float]:
    """(length [m], mass [kg]) of a segment for a person of the given height and mass."""
    m_frac, l_frac, _, _ = WINTER[segment]
    return l_frac * height_m, m_frac * mass_kg


def com_fraction(segment: str) -> float:
    """Centre of mass from the proximal end, as a fraction of the segment length."""
    return WINTER[segment][2]


def gyration_fraction(segment: str) -> float:
    """Radius of gyration about the centre of mass, as a fraction of the segment length."""
    return WINTER[segment][3]
