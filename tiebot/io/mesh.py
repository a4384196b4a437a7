"""Mesh files: binary PLY with per-vertex UV and per-face side, via ``plyfile``.

Layout written and expected:

* ``vertex``: ``x y z`` (float64, m) and, when present, ``s t`` (float32 UV; the names
  Blender and MeshLab use for texture coordinates);
* ``face``: ``vertex_indices`` (list of int32) and, when present, ``side`` (uint8: 0 front,
  1 back);
* any further elements hold integer index lists named by the writer (a template's
  ``midline``, ``keypoint``, ``candidate`` …), each with one property ``vertex_index``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from plyfile import PlyData, PlyElement, PlyParseError

from tiebot.io.atomic import atomic_path


class MeshFileError(ValueError):
    """A mesh file is missing, unreadable, or lacks a required element."""


@dataclass
class MeshData:
    """Arrays of one mesh file. ``indices`` holds the named index lists."""

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None
    face_side: np.ndarray | None = None
    indices: dict[str, np.ndarray] = field(default_factory=dict)
    comments: list[str] = field(default_factory=list)


def write_ply(path: str | Path, mesh: MeshData) -> None:
    """Write ``mesh`` to a binary little-endian PLY file, atomically."""
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int32)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"{path}: vertices must be (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or (f.size and (f.min() < 0 or f.max() >= len(v))):
        raise ValueError(f"{path}: faces must be (F, 3) indices into {len(v)} vertices")
    vdt = [("x", "f8"), ("y", "f8"), ("z", "f8")]
    if mesh.uv is not None:
        vdt += [("s", "f4"), ("t", "f4")]
    vert = np.empty(len(v), dtype=vdt)
    vert["x"], vert["y"], vert["z"] = v.T
    if mesh.uv is not None:
        vert["s"], vert["t"] = np.asarray(mesh.uv, dtype=np.float32).T
    fdt = [("vertex_indices", "i4", (3,))]
    if mesh.face_side is not None:
        fdt.append(("side", "u1"))
    face = np.empty(len(f), dtype=fdt)
    face["vertex_indices"] = f
    if mesh.face_side is not None:
        face["side"] = mesh.face_side
    elements = [PlyElement.describe(vert, "vertex"), PlyElement.describe(face, "face")]
    for name, idx in mesh.indices.items():
        arr = np.empty(len(idx), dtype=[("vertex_index", "i4")])
        arr["vertex_index"] = idx
        elements.append(PlyElement.describe(arr, name))
    ply = PlyData(elements, text=False, byte_order="<", comments=list(mesh.comments))
    with atomic_path(path) as tmp:
        ply.write(str(tmp))


def read_ply(path: str | Path) -> MeshData:
    """Read a PLY written by :func:`write_ply` (or any triangle PLY with x, y, z).

    Raises:
        MeshFileError: naming the file and what is missing.
    """
    path = Path(path)
    if not path.exists():
        raise MeshFileError(f"{path}: mesh file not found")
    try:
        ply = PlyData.read(str(path))
    except (PlyParseError, ValueError, EOFError) as exc:
        raise MeshFileError(f"{path}: not a readable PLY file ({exc})") from None
    names = [e.name for e in ply.elements]
    for need in ("vertex", "face"):
        if need not in names:
            raise MeshFileError(f"{path}: PLY has no '{need}' element (has {names})")
    vert = ply["vertex"].data
    vertices = np.stack([vert["x"], vert["y"], vert["z"]], axis=1).astype(np.float64)
    vprops = vert.dtype.names
    uv = None
    for a, b in (("s", "t"), ("u", "v"), ("texture_u", "texture_v")):
        if a in vprops and b in vprops:
            uv = np.stack([vert[a], vert[b]], axis=1).astype(np.float64)
            break
    fdata = ply["face"].data
    try:
        faces = np.stack([np.asarray(x, dtype=np.int64) for x in fdata["vertex_indices"]])
    except ValueError:
        raise MeshFileError(f"{path}: faces are not all triangles") from None
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise MeshFileError(f"{path}: faces are not all triangles")
    side = np.asarray(fdata["side"], dtype=np.uint8) if "side" in fdata.dtype.names else None
    indices = {
        e.name: np.asarray(e.data["vertex_index"], dtype=np.int64)
        for e in ply.elements
        if e.name not in ("vertex", "face") and "vertex_index" in e.data.dtype.names
    }
    return MeshData(vertices, faces, uv, side, indices, list(ply.comments))
