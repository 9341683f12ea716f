"""Frame names resolved by type: a link's frame wins over a joint's of the same name.

URDF keeps links and joints in two name spaces, and description packages use both for one name
(the Unitree Z1's fixed joint and link ``gripperStator``; the SO-100's revolute joint ``gripper``
moving the link ``jaw`` beside the link ``gripper``). Pinocchio makes a frame of each (BODY for the
link, JOINT or FIXED_JOINT for the joint), and asking it for the name alone fails ("Several frames
match the filter"). hsc asks for frames by name in three places (the tool frame, the flange frame,
the links of a sphere model) and always means the link when there is one, so :func:`frame_id`
takes, among the frames of that name: the one, if there is one; else the link's (BODY) frame; a
name two links share, or two frames of which neither is a link's, is ambiguous and refused in one
line. Two links of one name are also refused before Pinocchio reads the URDF
(:func:`check_unique_links`), with the name, where urdfdom's own message does not give it.
"""

from __future__ import annotations

from collections import Counter

import pinocchio as pin

from hsc.errors import ModelError

__all__ = ["check_unique_links", "frame_id", "has_frame"]


def _matches(model: pin.Model, name: str) -> list[int]:
    return [i for i, frame in enumerate(model.frames) if frame.name == name]


def has_frame(model: pin.Model, name: str) -> bool:
    """Whether any frame of ``model`` has this name."""
    return bool(_matches(model, name))


def frame_id(model: pin.Model, name: str, where: str) -> int:
    """The id of frame ``name`` by the rule of the module docstring; ModelError (one line) when it is
    missing or ambiguous. ``where`` starts the message (the URDF, the arm)."""
    ids = _matches(model, name)
    if len(ids) == 1:
        return ids[0]
    if not ids:
        names = sorted({f.name for f in model.frames if f.name != "universe"})
        raise ModelError(f"{where}: no frame {name!r}; frames: {', '.join(names)}")
    links = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    if len(links) == 1:
        return links[0]
    kinds = ", ".join(sorted(str(model.frames[i].type).rsplit(".", 1)[-1].lower() for i in ids))
    what = f"{len(links)} links" if links else f"{len(ids)} frames, none a link's"
    raise ModelError(f"{where}: frame name {name!r} is ambiguous: {what} carry it ({kinds})")


def check_unique_links(links: tuple[str, ...], where: str) -> None:
    """ModelError (one line) when two ``<link>`` elements share a name."""
    repeated = sorted(name for name, count in Counter(links).items() if count > 1)
    if repeated:
        raise ModelError(f"{where}: link name {repeated[0]!r} is ambiguous: {Counter(links)[repeated[0]]} links "
                         "carry it (a frame name must name one link)")
