"""
Colour codes the simulated camera paints and the perception modules look for.

A contract between ``sim_world.camera`` and the perception core: every object
fills the whole column height of the panoramic image at its bearing, and its
base colour is scaled by a depth shading factor in [0.35, 1] (brightness only,
so chromaticity is preserved).  Landmark posts carry a two-band code: the top
half of the image rows shows ``code[0]``, the bottom half ``code[1]``.
"""

from __future__ import annotations

import itertools

RGB = tuple[int, int, int]

TARGET_RGB: RGB = (230, 40, 40)          # the target robot: saturated red
OBSERVER_RGB: RGB = (40, 40, 230)        # the observer robot, seen by nobody here
OBSTACLE_RGB: RGB = (170, 170, 170)      # walls and obstacles: neutral grey
BACKGROUND_RGB: RGB = (0, 0, 0)          # nothing within range

# Landmark code colours: saturated and far from TARGET_RGB in chromaticity.
LANDMARK_PALETTE: tuple[RGB, ...] = (
    (40, 200, 40),    # green
    (230, 200, 30),   # yellow
    (30, 200, 220),   # cyan
    (200, 40, 220),   # magenta
    (240, 130, 20),   # orange
)

_CODES: tuple[tuple[int, int], ...] = tuple(
    itertools.permutations(range(len(LANDMARK_PALETTE)), 2))


def landmark_code(index: int) -> tuple[RGB, RGB]:
    """
    Return the (top, bottom) colours of the index-th landmark of a scenario (0-based).

    There are 20 distinct ordered codes; indices wrap around beyond that.
    """
    a, b = _CODES[index % len(_CODES)]
    return LANDMARK_PALETTE[a], LANDMARK_PALETTE[b]


def landmark_code_count() -> int:
    """How many distinct landmark codes exist."""
    return len(_CODES)
