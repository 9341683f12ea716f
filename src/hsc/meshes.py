"""A URDF's mesh files in what MuJoCo and the sphere fitter read: converted once, cached by content.

MuJoCo reads binary STL (up to 200 000 triangles), OBJ and its own MSH natively; those files are
used as they are, not a byte changed. An ASCII STL (MuJoCo reads binary only), a larger one and
every other format trimesh reads (Collada DAE through pycollada, PLY, OFF, glTF/GLB, ...) are
converted once into a binary STL (an OBJ above 200 000 triangles) of the whole file's triangles in
the mesh's own frame, metres (:func:`mujoco_mesh`); the sphere fitter reads the geometry MuJoCo
compiled from it (:mod:`hsc.urdf_model`), so both see the same triangles.

**Collada units and up axis.** A DAE's ``<asset><unit meter="s"/>`` says how many metres one unit
is: the vertices are multiplied by ``s`` (no ``<unit>``: 1, the format's default), as RViz does.
Its ``<asset><up_axis>`` is read (:func:`collada_asset`) and deliberately not applied: a URDF's
mesh is in its link frame as its numbers are written, whatever axis the exporter called up, which
is how ROS tools show them and how description packages are made. Turning a ``Y_UP`` file so that
its y points along z would break the packages that ship one: the TIAGo arm's ``Y_UP`` collision
DAE files coincide with the same links' STL visual meshes only unturned, and the ``Y_UP`` links of
the two flying arms of example-robot-data (hextilt, borinot) contain their child joints' origins
only unturned (turned, 4-15 cm outside; tests/test_meshes.py checks both). The node transforms of
the file's scene are applied (every instanced geometry's triangles, placed where the scene puts
them). Units of nested assets (a ``<node>``'s own ``<asset>``) are not read. A URDF
``<mesh scale>`` applies on top, as MuJoCo applies it.

**Cache.** The converted file is named by the SHA-256 of the source file's bytes and of the
conversion's version (:data:`CONVERSION`), in ``$HSC_MESH_CACHE`` or else
``$XDG_CACHE_HOME/hsc/meshes`` (``~/.cache/hsc/meshes``). It is written to a temporary name and
renamed, so concurrent processes never read half a file; a file already there is reused without
converting again. Changing the source's bytes changes the name; changing how the conversion works
changes :data:`CONVERSION`.

Errors are :class:`~hsc.errors.ModelError` with one line naming the URDF, the link and the file: a
missing file, an unknown format, a file that cannot be read or has no triangles.
"""

from __future__ import annotations

import hashlib
import os
import struct
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib.util import find_spec
from pathlib import Path

import numpy as np

from hsc.errors import ModelError

__all__ = ["CONVERSION", "NATIVE_FORMATS", "UP_AXES", "ColladaAsset", "cache_dir", "collada_asset",
           "compile_hint", "convertible_formats", "mesh_links", "mujoco_mesh", "read_triangles"]

CONVERSION = "hsc-mesh-1"  # the version of the conversion rule (part of every cache key)
NATIVE_FORMATS = (".stl", ".obj", ".msh")  # what MuJoCo reads itself: used as they are (STL: binary)
STL_MAX_FACES = 200_000  # MuJoCo's STL reader's limit
_SOURCES: dict[str, str] = {}  # converted file -> the URDF's file it was made from (for error lines)
UP_AXES = ("X_UP", "Y_UP", "Z_UP")


def convertible_formats() -> tuple[str, ...]:
    """The suffixes (``.dae``, ``.ply``, ...) converted through trimesh (empty without it)."""
    if find_spec("trimesh") is None:
        return ()
    import trimesh

    # native ones, point clouds (xyz), archives, 2D drawings (dxf), zipped Collada (its asset is inside)
    skip = {"stl", "stl_ascii", "obj", "xyz", "zip", "bz2", "tar.bz2", "tar.gz", "dxf", "zae"}
    return tuple(sorted("." + f for f in trimesh.available_formats() if f not in skip))


def cache_dir() -> Path:
    """Where converted meshes are kept (module docstring)."""
    explicit = os.environ.get("HSC_MESH_CACHE")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hsc" / "meshes"


@dataclass(frozen=True)
class ColladaAsset:
    """A Collada file's ``<unit meter>`` [m per file unit] and ``<up_axis>``."""

    meter: float = 1.0
    up_axis: str = "Y_UP"


def collada_asset(data: bytes, where: str) -> ColladaAsset:
    """The root ``<asset>``'s unit and up axis of Collada text ``data`` (defaults: 1 m, Y_UP)."""
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise ModelError(f"{where}: not a Collada file ({exc})") from None
    asset = next((child for child in root if child.tag.rsplit("}", 1)[-1] == "asset"), None)
    meter, up = 1.0, "Y_UP"
    for child in () if asset is None else asset:
        tag = child.tag.rsplit("}", 1)[-1]
        if tag == "unit" and child.get("meter") is not None:
            try:
                meter = float(str(child.get("meter")))
            except ValueError:
                raise ModelError(f"{where}: <unit meter={child.get('meter')!r}> is not a number") from None
            if not (np.isfinite(meter) and meter > 0):
                raise ModelError(f"{where}: <unit meter={child.get('meter')!r}> must be > 0")
        elif tag == "up_axis" and child.text:
            up = child.text.strip().upper()
            if up not in UP_AXES:
                raise ModelError(f"{where}: <up_axis>{child.text.strip()}</up_axis> is not X_UP, Y_UP or Z_UP")
    return ColladaAsset(meter, up)


def read_triangles(path: Path, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) [m], faces (F, 3)) of a mesh file trimesh reads, in the mesh's own frame (a
    Collada file's unit applied, its up axis not: module docstring)."""
    suffix = path.suffix.lower()
    if find_spec("trimesh") is None:
        raise ModelError(f"{where}: reading {suffix} meshes needs trimesh: pip install 'haptic-shared-control[sim]'")
    if suffix in (".dae", ".zae") and find_spec("collada") is None:
        raise ModelError(f"{where}: reading Collada meshes needs pycollada: pip install 'haptic-shared-control[sim]'")
    import trimesh

    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ModelError(f"{where}: cannot read it: {exc.strerror or exc}") from None
    asset = collada_asset(data, where) if suffix == ".dae" else ColladaAsset(1.0, "Z_UP")
    try:
        import io

        loaded = trimesh.load(io.BytesIO(data), file_type=suffix[1:], force="scene", process=False)
        geometry = loaded.to_geometry() if isinstance(loaded, trimesh.Scene) else loaded
    except Exception as exc:  # trimesh and its readers raise anything (ValueError, KeyError, XML errors)
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise ModelError(f"{where}: cannot read it as {suffix}: {reason[:200]}") from None
    vertices = np.asarray(getattr(geometry, "vertices", np.zeros((0, 3))), float).reshape(-1, 3)
    faces = np.asarray(getattr(geometry, "faces", np.zeros((0, 3))), int).reshape(-1, 3)
    if len(faces) == 0 or not np.isfinite(vertices).all():
        raise ModelError(f"{where}: no triangles in it" if len(faces) == 0 else f"{where}: non-finite vertices")
    vertices = asset.meter * vertices
    return vertices, faces


def _binary_stl(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    tris = vertices[faces].astype(np.float32)  # (F, 3, 3)
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.where(length > 0, normals / np.where(length > 0, length, 1.0), 0.0).astype(np.float32)
    records = np.zeros(len(faces), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    records["n"], records["v"] = normals, tris
    return b"hsc mesh".ljust(80, b" ") + struct.pack("<I", len(faces)) + records.tobytes()


def _obj(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    lines = ["# hsc mesh"] + [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    return ("\n".join(lines) + "\n").encode()


def _stl_kind(path: Path, where: str) -> str:
    """"binary" (a binary STL MuJoCo reads: its size is 84 + 50 bytes per triangle, 1 to
    STL_MAX_FACES of them), "convert" (ASCII STL, or a binary one with more triangles), else
    ModelError."""
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(84)
    except OSError as exc:
        raise ModelError(f"{where}: cannot read it: {exc.strerror or exc}") from None
    if len(head) == 84:
        count = struct.unpack("<I", head[80:84])[0]
        if size == 84 + 50 * count:
            if count == 0:
                raise ModelError(f"{where}: no triangles in it")
            return "binary" if count <= STL_MAX_FACES else "convert"
    if head.lstrip()[:5].lower() == b"solid":
        return "convert"  # ASCII STL: MuJoCo reads binary only
    raise ModelError(f"{where}: not an STL file (neither binary, {size} bytes, nor ASCII)")


def mujoco_mesh(path: Path, where: str) -> Path:
    """The file MuJoCo reads for the URDF mesh file ``path``: itself for STL/OBJ/MSH, else the cached
    conversion (module docstring). ``where`` (URDF and link) starts every error line."""
    suffix = path.suffix.lower()
    where = f"{where}: mesh {path}"
    if not path.is_file():
        raise ModelError(f"{where}: no such file")
    if suffix == ".stl":
        kind = _stl_kind(path, where)
        if kind == "binary":
            return path  # as it is: not a byte changes
    elif suffix in NATIVE_FORMATS:
        return path
    elif suffix not in convertible_formats():
        known = ", ".join((*NATIVE_FORMATS, *convertible_formats()))
        raise ModelError(f"{where}: unknown mesh format {suffix or '(no suffix)'!r} (hsc reads {known})")
    try:
        digest = hashlib.sha256(CONVERSION.encode() + b"\0" + suffix.encode() + b"\0" + path.read_bytes())
    except OSError as exc:
        raise ModelError(f"{where}: cannot read it: {exc.strerror or exc}") from None
    folder = cache_dir()
    for cached in (folder / f"{digest.hexdigest()}.stl", folder / f"{digest.hexdigest()}.obj"):
        if cached.is_file():
            _SOURCES[str(cached)] = str(path)
            return cached
    vertices, faces = read_triangles(path, where)
    # MuJoCo's STL reader takes at most STL_MAX_FACES triangles: a finer mesh goes to OBJ
    target = folder / f"{digest.hexdigest()}.{'stl' if len(faces) <= STL_MAX_FACES else 'obj'}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, temporary = tempfile.mkstemp(dir=folder, prefix=".part-", suffix=target.suffix)
        with os.fdopen(fd, "wb") as out:
            out.write(_binary_stl(vertices, faces) if target.suffix == ".stl" else _obj(vertices, faces))
        os.replace(temporary, target)
    except OSError as exc:
        raise ModelError(f"{where}: cannot write its conversion into {folder}: {exc.strerror or exc}") from None
    _SOURCES[str(target)] = str(path)
    return target


def compile_hint(spec: object, message: str) -> str:
    """For a MuJoCo compile error naming a mesh element (``Element name 'X'``): `` (mesh <file> of
    link '<link>')`` with the URDF's own file (not its conversion), else empty."""
    import re

    found = re.search(r"Element name '([^']*)'", message)
    if not found:
        return ""
    name = found.group(1)
    files = {str(getattr(m, "name", "")): str(getattr(m, "file", "")) for m in getattr(spec, "meshes", ())}
    if name not in files:
        return ""
    source = _SOURCES.get(files[name], files[name])
    return f" (mesh {source} of link {mesh_links(spec).get(name, '?')!r})"


def mesh_links(spec: object) -> dict[str, str]:
    """Mesh asset name -> the link (body) of the first collision geom using it, in a MuJoCo spec of a URDF."""
    out: dict[str, str] = {}
    for geom in getattr(spec, "geoms", ()):
        name = getattr(geom, "meshname", "")
        if name and name not in out:
            out[name] = str(getattr(getattr(geom, "parent", None), "name", "") or "?")
    return out
