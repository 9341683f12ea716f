"""Pinocchio's joint and frame placements read in place, as rows (hsc.arm reads them after every pass).

Frames and units: placements are world <- joint (or frame); metres.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["PlacementRows"]

_PLACEMENT_WIDTH = 12  # an SE3 placement row: rotation column by column (9), translation (3)


class PlacementRows:
    """Some consecutive placements (SE3) of a Pinocchio data vector (data.oMi, data.oMf) as a
    (count, 12) array of rows in SE3's memory layout: the rotation column by column (row[3 c + r] =
    R[r, c]), then the translation (row[9:12]).

    Pinocchio's binding hands each SE3's rotation and translation out as views of the data's own
    memory, and the vector's elements lie evenly spaced (std::vector), so when the layout checked
    here holds, ``rows`` is one read-only view over all of them, current after every pass at no
    cost. On a build laid out otherwise ``rows`` is a copy, and :meth:`refresh` fills it per pass.
    """

    def __init__(self, data: pin.Data, vector: str, first: int, count: int) -> None:
        self._data, self._vector, self._first, self._count = data, vector, first, count
        live = _placement_view(getattr(data, vector), first, count)
        self.live = live is not None
        self.rows = live if live is not None else np.zeros((count, _PLACEMENT_WIDTH))
        self.refresh()

    def refresh(self) -> None:
        """Copy the placements into ``rows`` (nothing to do when ``rows`` is a live view)."""
        if self.live:
            return
        placements = getattr(self._data, self._vector)
        for k in range(self._count):
            M = placements[self._first + k]
            self.rows[k, :9] = M.rotation.ravel(order="F")
            self.rows[k, 9:] = M.translation


def _placement_view(placements: object, first: int, count: int) -> np.ndarray | None:
    """A read-only (count, 12) view of ``placements[first:first + count]`` in Pinocchio's memory,
    or None unless every element's rotation (column-major, contiguous) and translation are views
    lying where that layout puts them."""
    item = np.dtype(float).itemsize
    elements = [placements[first + k] for k in range(count)]  # type: ignore[index]
    rotations, translations = [M.rotation for M in elements], [M.translation for M in elements]

    def address(a: np.ndarray) -> int:
        return int(a.__array_interface__["data"][0])

    start = address(rotations[0])
    step = address(rotations[1]) - start if count > 1 else _PLACEMENT_WIDTH * item
    for k, (R, p) in enumerate(zip(rotations, translations, strict=True)):
        if (R.flags.owndata or p.flags.owndata or R.dtype != float or p.dtype != float or R.strides != (item, 3 * item)
                or p.strides != (item,) or address(R) != start + k * step or address(p) != address(R) + 9 * item):
            return None
    return np.lib.stride_tricks.as_strided(rotations[0], shape=(count, _PLACEMENT_WIDTH), strides=(step, item),
                                           writeable=False)
