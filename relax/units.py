"""Units: metres and radians inside the toolkit; millimetres and degrees at its edges.

Every conversion between the internal units and the ones people read (reports, tables, the
command line, noise levels typed by a user) goes through these names, so that a factor is never
written, or inverted, by hand. Each works on numbers and arrays alike.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DEG_PER_RAD", "MM_PER_M", "rad_to_deg", "deg_to_rad", "m_to_mm", "mm_to_m"]

#: Degrees in one radian.
DEG_PER_RAD = 180.0 / np.pi
#: Millimetres in one metre.
MM_PER_M = 1e3


def rad_to_deg(x):
    """Radians to degrees."""
    return np.multiply(x, DEG_PER_RAD)


def deg_to_rad(x):
    """Degrees to radians."""
    return np.multiply(x, np.pi / 180.0)


def m_to_mm(x):
    """Metres to millimetres."""
    return np.multiply(x, MM_PER_M)


def mm_to_m(x):
    """Millimetres to metres."""
    return np.multiply(x, 1.0 / MM_PER_M)
