"""Fiducial tags on the simulated objects, so that a camera in the plant can detect them.

A lab sticks an AprilTag (family 36h11) on the objects a camera has to find; the plant does the
same with visual-only geoms (no contacts, no mass, so physics is unchanged): a white plate over
the object's top face (+z of the object's frame) and one thin black box per run of black cells.
The tag is 8 x 8 cells (6 x 6 data bits and a black border), centred on the face. Seen from
above the face (looking along the object's -z), the printed tag's top is the object's +y and its
right the object's +x, so OpenCV's marker frame (x right, y up on the printed tag, z out of it) is
the object's frame moved to the centre of the top face.

``MARKERS`` says which tag the object of each role of the layout (``[roles]``: B's target, the
object A grasps) carries, whatever the object is called; :func:`tag_for` sizes it to the object's
top face and :func:`add_markers` adds the geoms to the object's MJCF body. The code words are
those of the 36h11 family (bit 1 = white cell, row-major
from the top-left data cell), checked against OpenCV's dictionary by the tests.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

__all__ = ["MARKERS", "MARKER_THICKNESS", "TAG36H11_CODES", "TagMarker", "add_markers", "is_tag_geom", "tag_cells",
           "tag_for"]

TAG36H11_CODES = {0: 0x21A146BAB, 1: 0x92D18FE9B, 2: 0x7089014BB}
TAG_BORDER_CELLS = 1  # black border cells on each side of the 6 x 6 data bits
_DATA_CELLS = 6
_PLATE_THICKNESS = 0.0002  # [m] white plate over the face
_CELL_THICKNESS = 0.0002  # [m] black cells over the plate
MARKER_THICKNESS = _PLATE_THICKNESS + _CELL_THICKNESS  # [m] the tag's surface above the object's face
_WHITE = "0.93 0.93 0.93 1"
_BLACK = "0.03 0.03 0.03 1"


@dataclass(frozen=True)
class TagMarker:
    """An AprilTag 36h11 ``tag_id`` whose black square is ``size`` [m] wide, on the +z face."""

    tag_id: int
    size: float  # [m] edge of the black square (8 cells)
    family: str = "apriltag_36h11"

    @property
    def cell(self) -> float:
        """[m] edge of one cell."""
        return self.size / (_DATA_CELLS + 2 * TAG_BORDER_CELLS)


# tag ids by the object's role in the layout ([roles]): B's target and the object A grasps
MARKERS = {"target": 0, "grasp": 1}
TAG_FACE_SHARE = 0.8  # the black square's edge over the top face's shorter edge


def tag_for(role: str, size: tuple[float, float, float] | np.ndarray) -> TagMarker:
    """The tag of the object with ``role`` ("target" or "grasp") whose box has full edges ``size``
    [m]: 80 % of the top face's shorter edge (rounded to the micrometre), so 32 mm on the paper's
    parallelepiped (4 cm face) and 40 mm on its cube (5 cm)."""
    if role not in MARKERS:
        raise ValueError(f"no tag for role {role!r}; roles: {', '.join(MARKERS)}")
    return TagMarker(MARKERS[role], round(TAG_FACE_SHARE * min(float(size[0]), float(size[1])), 6))


def tag_cells(tag_id: int) -> np.ndarray:
    """The tag's 8 x 8 cells, True = white, row 0 at the printed tag's top."""
    code = TAG36H11_CODES[tag_id]
    n = _DATA_CELLS + 2 * TAG_BORDER_CELLS
    cells = np.zeros((n, n), dtype=bool)
    for k in range(_DATA_CELLS * _DATA_CELLS):
        bit = (code >> (_DATA_CELLS * _DATA_CELLS - 1 - k)) & 1
        cells[TAG_BORDER_CELLS + k // _DATA_CELLS, TAG_BORDER_CELLS + k % _DATA_CELLS] = bool(bit)
    return cells


def _visual_geom(body: ET.Element, name: str, half: tuple[float, float, float], pos: tuple[float, float, float],
                 rgba: str) -> None:
    ET.SubElement(body, "geom", attrib={
        "name": name, "type": "box", "size": " ".join(repr(float(v)) for v in half),
        "pos": " ".join(repr(float(v)) for v in pos), "rgba": rgba, "contype": "0", "conaffinity": "0",
        "density": "0", "group": "0"})


_TAG_NAME = "/tag/"  # geoms "<prefix>/tag/..."


def is_tag_geom(name: str) -> bool:
    """True for the name of a geom :func:`add_markers` made."""
    return _TAG_NAME in name


def add_markers(body: ET.Element, role: str | None, size: tuple[float, float, float], prefix: str) -> None:
    """Add the tag of an object with ``role`` ("target", "grasp"; None: no tag) to its MJCF ``body``,
    whose box has full edges ``size`` [m]; geoms are named ``"<prefix>/tag/..."``."""
    if role is None:
        return
    marker = tag_for(role, size)
    top = 0.5 * size[2]
    _visual_geom(body, f"{prefix}{_TAG_NAME}plate", (0.5 * size[0], 0.5 * size[1], 0.5 * _PLATE_THICKNESS),
                 (0.0, 0.0, top + 0.5 * _PLATE_THICKNESS), _WHITE)
    cells = tag_cells(marker.tag_id)
    n, c = cells.shape[0], marker.cell
    z = top + _PLATE_THICKNESS + 0.5 * _CELL_THICKNESS
    for row in range(n):
        col = 0
        while col < n:
            if cells[row, col]:
                col += 1
                continue
            start = col
            while col < n and not cells[row, col]:
                col += 1
            # cell (row, col) centre: x = (col - (n-1)/2) c, y = ((n-1)/2 - row) c (printed top = +y)
            x = (0.5 * (start + col - 1) - 0.5 * (n - 1)) * c
            y = (0.5 * (n - 1) - row) * c
            _visual_geom(body, f"{prefix}{_TAG_NAME}{row}_{start}",
                         (0.5 * c * (col - start), 0.5 * c, 0.5 * _CELL_THICKNESS), (x, y, z), _BLACK)
