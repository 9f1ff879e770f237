"""Semantic classes of the simulated buildings: S3DIS-like fine classes and the four super-classes."""

from __future__ import annotations

import enum

import numpy as np


class FineClass(enum.IntEnum):
    """What a cell or pixel shows, in the spirit of the S3DIS labels."""

    FLOOR = 0
    WALL = 1
    CEILING = 2
    DOOR = 3
    WINDOW = 4
    COLUMN = 5
    BEAM = 6
    TABLE = 7
    CHAIR = 8
    SOFA = 9
    BOOKCASE = 10
    BOARD = 11
    CLUTTER = 12
    OTHER = 13


class SuperClass(enum.IntEnum):
    """The classes the segmentation network predicts."""

    FLOOR = 0
    STRUCTURE = 1
    FURNITURE = 2
    CLUTTER = 3


NUM_FINE_CLASSES = len(FineClass)
NUM_SUPER_CLASSES = len(SuperClass)

_SUPER_OF_FINE = {
    FineClass.FLOOR: SuperClass.FLOOR,
    FineClass.WALL: SuperClass.STRUCTURE,
    FineClass.CEILING: SuperClass.STRUCTURE,
    FineClass.DOOR: SuperClass.STRUCTURE,
    FineClass.WINDOW: SuperClass.STRUCTURE,
    FineClass.COLUMN: SuperClass.STRUCTURE,
    FineClass.BEAM: SuperClass.STRUCTURE,
    FineClass.TABLE: SuperClass.FURNITURE,
    FineClass.CHAIR: SuperClass.FURNITURE,
    FineClass.SOFA: SuperClass.FURNITURE,
    FineClass.BOOKCASE: SuperClass.FURNITURE,
    FineClass.BOARD: SuperClass.CLUTTER,
    FineClass.CLUTTER: SuperClass.CLUTTER,
    FineClass.OTHER: SuperClass.CLUTTER,
}

FINE_TO_SUPER = np.array([_SUPER_OF_FINE[c] for c in FineClass], dtype=np.uint8)
"""Lookup table: ``FINE_TO_SUPER[fine_ids]`` gives super-class ids."""
