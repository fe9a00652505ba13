"""How many metres one unit of a motion's file is: engines want metres, BVH files carry no unit.

A BVH says nothing about its unit. A human skeleton tells it, though: ZEGGS, BEAT and Bandai stand
100 to 200 units tall (centimetres), SMPL-X and most engine rigs 1 to 2 (metres). Sizes that fit
neither (a child's hand, a giant) are refused, and the user says ``--units cm|m``.
"""

from __future__ import annotations

import numpy as np

from ohgesture.errors import OhgestureError
from ohgesture.motion.skeleton import Skeleton
from ohgesture.motion.subsets import rest_positions

METRES_PER_UNIT = {"m": 1.0, "cm": 0.01}
METRE_RANGE = (0.3, 3.0)
"""Largest rest-pose extent (height or arm span) of a human skeleton written in metres; an upper body
alone is still about as wide as it is tall, so 0.3 m is generous."""


def rest_extent(skeleton: Skeleton) -> float:
    """The largest side of the rest pose's bounding box, in file units: height, or arm span."""
    positions = rest_positions(skeleton)  # (J, 3)
    return float(np.max(positions.max(axis=0) - positions.min(axis=0)))


def metres_per_unit(skeleton: Skeleton, units: str | None = None) -> float:
    """``units`` ('cm' or 'm') as metres, or the unit the skeleton's size tells when ``units`` is None."""
    if units is not None:
        if units not in METRES_PER_UNIT:
            raise OhgestureError(f"unknown unit {units!r}: use one of {', '.join(METRES_PER_UNIT)}")
        return METRES_PER_UNIT[units]
    extent = rest_extent(skeleton)
    low, high = METRE_RANGE
    if low <= extent <= high:
        return 1.0
    if 100 * low <= extent <= 100 * high:
        return 0.01
    raise OhgestureError(f"cannot tell the skeleton's unit from its size ({extent:g} units across): "
                         "give --units cm or --units m")
