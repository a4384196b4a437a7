"""RGB-D rendering of cloth meshes on a table with PyBullet's CPU renderer (headless).

The paper renders its training point clouds in PyBullet; we use its TinyRenderer, which needs
no GPU or display. Each cloth is drawn as two textured layers offset ±``side_offset`` along
the vertex normals: the front layer on the +normal side, the back layer (reversed winding,
other colour) on the -normal side. Whichever side faces the camera is therefore the one seen,
whether or not the renderer culls back faces.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pybullet as pb

from tiebot.config import RenderConfig
from tiebot.render.camera import PinholeCamera
from tiebot.render.ground_truth import uv_image
from tiebot.render.textures import cloth_texture

_GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass
class ClothMesh:
    """A cloth to draw: positions (V, 3) m in world, faces (F, 3) front-wound, uv (V, 2)."""

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    aspect: float = 1.0  # physical length / width of the uv square, so the pattern is isotropic


@dataclass
class Occluder:
    """A hand or a parallel gripper reaching down to ``position`` (world, m)."""

    position: tuple[float, float, float]
    kind: str = "hand"
    yaw: float = 0.0  # rad, about world z


@dataclass
class RGBD:
    """One rendered view.

    Attributes:
        color: (H, W, 3) uint8 RGB.
        depth: (H, W) float32 metres along the optical axis; NaN where nothing was hit.
        cloth_mask: (H, W) bool, visible cloth pixels (occluders excluded).
        occluder_mask: (H, W) bool, visible hand/gripper pixels.
        uv: (H, W, 2) float32 material coordinate of each cloth pixel (NaN elsewhere), when
            asked for (see :mod:`tiebot.render.ground_truth`).
    """

    color: np.ndarray
    depth: np.ndarray
    cloth_mask: np.ndarray
    occluder_mask: np.ndarray
    uv: np.ndarray | None = None


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals of a triangle mesh."""
    v = np.asarray(vertices, dtype=np.float64)
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(norm > 0, norm, 1.0)


def projection_matrix(cam: PinholeCamera) -> np.ndarray:
    """OpenGL projection (4, 4) reproducing the pinhole ``K`` for a top-left image origin.

    The half-pixel terms were measured against TinyRenderer's rasteriser (tests/render):
    with them, a patch's centroid lands within 0.3 px (rasterisation) of K's projection.
    """
    W, H, n, f = cam.width, cam.height, cam.near, cam.far
    fx, fy, cx, cy = cam.K[0, 0], cam.K[1, 1], cam.K[0, 2], cam.K[1, 2]
    return np.array(
        [
            [2 * fx / W, 0.0, 1.0 - 2 * cx / W, 0.0],
            [0.0, 2 * fy / H, 2 * (cy + 1) / H - 1.0, 0.0],
            [0.0, 0.0, -(f + n) / (f - n), -2 * f * n / (f - n)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )


def view_matrix(cam: PinholeCamera) -> np.ndarray:
    """OpenGL view matrix (world → GL eye frame) of the camera pose."""
    return np.linalg.inv(cam.pose @ _GL_FROM_CV)


@dataclass
class Renderer:
    """Headless PyBullet renderer holding one table and textures for front and back sides.

    Use as a context manager, or call :meth:`close`.
    """

    cfg: RenderConfig = field(default_factory=RenderConfig)
    seed: int = 0
    table_size: float = 3.0

    def __post_init__(self) -> None:
        self._client = pb.connect(pb.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix="tiebot-tex-")
        self._textures: dict[tuple[str, int], int] = {}
        half = self.table_size / 2
        vs = pb.createVisualShape(
            pb.GEOM_BOX,
            halfExtents=[half, half, 0.01],
            rgbaColor=[c / 255 for c in self.cfg.table_color] + [1.0],
            physicsClientId=self._client,
        )
        self._table = pb.createMultiBody(baseVisualShapeIndex=vs, basePosition=[0, 0, -0.01], physicsClientId=self._client)
        self._bodies: list[int] = []

    def _texture(self, side: str, aspect: float) -> int:
        key = (side, max(1, round(aspect)))
        if key not in self._textures:
            rgb = self.cfg.front_color if side == "front" else self.cfg.back_color
            img = cloth_texture(rgb, self.cfg.texture_size, seed=self.seed * 2 + (side == "back"), aspect=key[1])
            path = Path(self._tmp.name) / f"{side}-{key[1]}.png"
            cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            self._textures[key] = pb.loadTexture(str(path), physicsClientId=self._client)
        return self._textures[key]

    def close(self) -> None:
        if self._client is not None:
            pb.disconnect(self._client)
            self._client = None
            self._tmp.cleanup()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- scene ------------------------------------------------------------------------------

    def _mesh_body(self, v: np.ndarray, f: np.ndarray, uv: np.ndarray, n: np.ndarray, texture: int) -> int:
        vs = pb.createVisualShape(
            pb.GEOM_MESH,
            vertices=v.tolist(),
            indices=f.astype(np.int32).ravel().tolist(),
            uvs=uv.tolist(),
            normals=n.tolist(),
            physicsClientId=self._client,
        )
        body = pb.createMultiBody(baseVisualShapeIndex=vs, basePosition=[0, 0, 0], physicsClientId=self._client)
        pb.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=self._client)
        return body

    def _add_cloth(self, cloth: ClothMesh) -> list[int]:
        v = np.asarray(cloth.vertices, dtype=np.float64)
        n = vertex_normals(v, cloth.faces)
        eps = self.cfg.side_offset
        front = self._mesh_body(v + eps * n, cloth.faces, cloth.uv, n, self._texture("front", cloth.aspect))
        back = self._mesh_body(v - eps * n, cloth.faces[:, ::-1], cloth.uv, -n, self._texture("back", cloth.aspect))
        return [front, back]

    def _add_occluder(self, occ: Occluder) -> list[int]:
        c = self._client
        x, y, z = occ.position
        q = pb.getQuaternionFromEuler([0, 0, occ.yaw])
        if occ.kind == "hand":
            skin = [0.86, 0.67, 0.55, 1.0]
            palm = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.045, 0.04, 0.015], rgbaColor=skin, physicsClientId=c)
            arm = pb.createVisualShape(pb.GEOM_CYLINDER, radius=0.03, length=0.5, rgbaColor=[0.25, 0.3, 0.45, 1], physicsClientId=c)
            bodies = [
                pb.createMultiBody(baseVisualShapeIndex=palm, basePosition=[x, y, z + 0.03], baseOrientation=q, physicsClientId=c),
                pb.createMultiBody(baseVisualShapeIndex=arm, basePosition=[x, y, z + 0.3], physicsClientId=c),
            ]
        elif occ.kind == "gripper":
            grey = [0.55, 0.57, 0.6, 1.0]
            body = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.04, 0.02, 0.03], rgbaColor=grey, physicsClientId=c)
            finger = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.006, 0.012, 0.025], rgbaColor=grey, physicsClientId=c)
            arm = pb.createVisualShape(pb.GEOM_CYLINDER, radius=0.035, length=0.5, rgbaColor=[0.3, 0.3, 0.32, 1], physicsClientId=c)
            rot = np.array(pb.getMatrixFromQuaternion(q)).reshape(3, 3)
            bodies = [pb.createMultiBody(baseVisualShapeIndex=body, basePosition=[x, y, z + 0.08], baseOrientation=q, physicsClientId=c)]
            for s in (-1, 1):
                off = rot @ [s * 0.022, 0.0, 0.0]
                bodies.append(
                    pb.createMultiBody(
                        baseVisualShapeIndex=finger, basePosition=[x + off[0], y + off[1], z + 0.03], baseOrientation=q, physicsClientId=c
                    )
                )
            bodies.append(pb.createMultiBody(baseVisualShapeIndex=arm, basePosition=[x, y, z + 0.36], physicsClientId=c))
        else:
            raise ValueError(f"occluder kind must be 'hand' or 'gripper', got {occ.kind!r}")
        return bodies

    def _clear(self) -> None:
        for b in self._bodies:
            pb.removeBody(b, physicsClientId=self._client)
        self._bodies = []

    # --- rendering --------------------------------------------------------------------------

    def render(
        self, cam: PinholeCamera, cloths: list[ClothMesh], occluders: list[Occluder] = (), uv: bool = False
    ) -> RGBD:
        """Render colour, depth and masks of ``cloths`` (and ``occluders``) from ``cam``.

        With ``uv``, also the ground-truth material coordinate of every visible cloth pixel.
        """
        self._clear()
        cloth_ids, occ_ids = [], []
        for cl in cloths:
            cloth_ids += self._add_cloth(cl)
        for oc in occluders:
            occ_ids += self._add_occluder(oc)
        self._bodies = cloth_ids + occ_ids
        _, _, rgba, zbuf, seg = pb.getCameraImage(
            cam.width,
            cam.height,
            viewMatrix=view_matrix(cam).T.ravel().tolist(),
            projectionMatrix=projection_matrix(cam).T.ravel().tolist(),
            renderer=pb.ER_TINY_RENDERER,
            lightDirection=[0.3, -0.4, 1.0],
            lightAmbientCoeff=0.55,
            lightDiffuseCoeff=0.5,
            lightSpecularCoeff=0.05,
            shadow=0,
            physicsClientId=self._client,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(cam.height, cam.width)
        seg = np.asarray(seg, dtype=np.int64).reshape(cam.height, cam.width)
        n, f = cam.near, cam.far
        depth = (f * n / (f - (f - n) * zbuf)).astype(np.float32)
        depth[zbuf >= 1.0 - 1e-7] = np.nan
        cloth_mask = np.isin(seg, cloth_ids)
        uv_img = None
        if uv and cloths:
            offsets = np.cumsum([0] + [len(c.vertices) for c in cloths])
            uv_img = uv_image(
                cam,
                np.concatenate([c.vertices for c in cloths]),
                np.concatenate([c.faces + o for c, o in zip(cloths, offsets)]),
                np.concatenate([c.uv for c in cloths]),
                cloth_mask,
            )
        return RGBD(
            color=np.ascontiguousarray(rgba[..., :3]),
            depth=depth,
            cloth_mask=cloth_mask,
            occluder_mask=np.isin(seg, occ_ids),
            uv=uv_img,
        )
