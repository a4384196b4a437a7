"""Run the stages ``keypoints`` and ``keypoint_table`` on the `device` image at the paper's training
budget (issue 5: "the paper's 80 epochs and 500 shapes belong to the paper-size profile").

    python3 scripts/device/kp_paper.py keypoints --cases knot      # the initial detector
    python3 scripts/device/kp_paper.py keypoint_table               # Table 3
    python3 scripts/device/kp_paper.py --check                      # Warp's closest faces = Open3D's?

The params are params.yaml with ``profiles.paper.keypoints`` merged over ``keypoints`` (only
that block: the demo and template stay the default profile's, whose data are carried) and
``--set KEY=VALUE`` on top (dotted keys under ``keypoints``; ``eval.real=null`` skips tie1).
Other arguments go to the stage (``--models``, ``--reports``, ``--out``: the stages' defaults
otherwise); the params copy is written to ``$OUT/params_kp_paper.yaml`` (or /tmp).

Two stand-ins for the GPU image, which lacks Open3D (a 100 MB wheel that also needs
libusb, not carried):

* Open3D is stubbed, and its two calls on this path are answered by Warp's BVH, the same
  queries: :func:`tiebot.cloth.keypoint_frames.closest_faces` (the labels' nearest triangle,
  ``wp.mesh_query_point_no_sign``) and :func:`tiebot.render.ground_truth.cast_first_hits` (the
  UV transfer of the demo's true mesh to the template, ``wp.mesh_query_ray``). ``--check``
  compares them with Open3D where it is installed (this repository's CPU machine).
* The training clouds are rendered in parallel processes (``KP_RENDER_WORKERS``, default all
  cores): the stage renders them serially, which at 500 shapes a retrain would take most of a
  10-minute device call. Each chunk of shapes gets its own seed, so the clouds are another draw
  than a serial run's of the same seed.
"""

from __future__ import annotations

import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stub_run import stub  # noqa: E402

if "--check" not in sys.argv:
    stub(("open3d",))

import warp as wp  # noqa: E402

import tiebot.cloth.keypoint_frames as keypoint_frames  # noqa: E402
import tiebot.cloth.material as material  # noqa: E402
import tiebot.render.ground_truth as ground_truth  # noqa: E402
import tiebot.real2sim.keypoint_retrain as keypoint_retrain  # noqa: E402
from tiebot.config import _deep_merge  # noqa: E402
from tiebot.io.workers import process_pool  # noqa: E402
from tiebot.real2sim.keypoint_data import CloudSet, Shapes, render_clouds  # noqa: E402

wp.config.quiet = True


@wp.kernel
def _closest(mesh: wp.uint64, points: wp.array(dtype=wp.vec3), face: wp.array(dtype=wp.int32), uv: wp.array(dtype=wp.vec2)):
    i = wp.tid()
    q = wp.mesh_query_point_no_sign(mesh, points[i], 1.0e6)
    face[i] = q.face
    uv[i] = wp.vec2(q.u, q.v)


def _mesh_query(kernel, vertices: np.ndarray, faces: np.ndarray, queries: np.ndarray, dtype) -> tuple[np.ndarray, np.ndarray]:
    """Run ``kernel`` (mesh, queries, face out, uv out) on the CPU over a Warp mesh of the
    triangles; face (N,) and the barycentric weights (N, 3) in the triangle's vertex order."""
    with wp.ScopedDevice("cpu"):
        mesh = wp.Mesh(points=wp.array(np.asarray(vertices, np.float32), dtype=wp.vec3),
                       indices=wp.array(np.asarray(faces, np.int32).ravel(), dtype=wp.int32))
        q = wp.array(np.ascontiguousarray(queries, np.float32), dtype=dtype)
        face = wp.zeros(len(queries), dtype=wp.int32)
        uv = wp.zeros(len(queries), dtype=wp.vec2)
        wp.launch(kernel, dim=len(queries), inputs=[mesh.id, q, face, uv])
        u, v = uv.numpy().astype(np.float64).T
    # Warp's point is u * a + v * b + (1 - u - v) * c (wp.mesh_eval_position).
    return face.numpy().astype(np.int64), np.c_[u, v, 1.0 - u - v]


def warp_closest_faces(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`tiebot.cloth.keypoint_frames.closest_faces` by Warp: nearest triangle (N,) and
    barycentric weights (N, 3) of each point."""
    return _mesh_query(_closest, vertices, faces, points, wp.vec3)


@wp.kernel
def _first_hit(mesh: wp.uint64, rays: wp.array(dtype=wp.spatial_vector), face: wp.array(dtype=wp.int32), uv: wp.array(dtype=wp.vec2)):
    i = wp.tid()
    r = rays[i]
    q = wp.mesh_query_ray(mesh, wp.spatial_top(r), wp.normalize(wp.spatial_bottom(r)), 1.0e6)
    face[i] = -1
    if q.result:
        face[i] = q.face
        uv[i] = wp.vec2(q.u, q.v)


def warp_cast_first_hits(vertices: np.ndarray, faces: np.ndarray, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`tiebot.render.ground_truth.cast_first_hits` by Warp: first triangle hit by each ray
    (N, 6) (-1 on a miss) and the barycentric weights (N, 3) of the hit."""
    return _mesh_query(_first_hit, vertices, faces, rays, wp.spatial_vector)


_open3d_closest_faces, _open3d_cast_first_hits = keypoint_frames.closest_faces, ground_truth.cast_first_hits
keypoint_frames.closest_faces = warp_closest_faces
ground_truth.cast_first_hits = material.cast_first_hits = warp_cast_first_hits

_POOL: ProcessPoolExecutor | None = None


def _chunk(args):
    return render_clouds(*args)


def parallel_render_clouds(tpl, shapes, cam, params, points, render_cfg, seed, progress=None, hand=None, hand_points=0):
    """:func:`tiebot.real2sim.keypoint_data.render_clouds` over chunks of shapes in worker
    processes; chunk i is rendered with seed ``seed * 1009 + i``."""
    global _POOL
    workers = int(os.environ.get("KP_RENDER_WORKERS", os.cpu_count() or 1))
    if _POOL is None:
        _POOL = process_pool(workers)
    parts = [c for c in np.array_split(np.arange(len(shapes.positions)), workers) if len(c)]
    jobs = [(tpl, Shapes(shapes.positions[c], shapes.controls[c]), cam, params, points, render_cfg, seed * 1009 + i, None, hand,
             hand_points) for i, c in enumerate(parts)]
    out = []
    for c, clouds in zip(parts, _POOL.map(_chunk, jobs)):
        out.append(clouds)
        if progress is not None:
            progress.update(len(c))
    return CloudSet.concat(out)


keypoint_retrain.render_clouds = parallel_render_clouds


def paper_params(src: Path, dst: Path, sets: list[str]) -> Path:
    """params.yaml with ``profiles.paper.keypoints`` deep-merged over ``keypoints``, and ``sets``."""
    import yaml

    p = yaml.safe_load(src.read_text())
    p["keypoints"] = _deep_merge(p["keypoints"], p["profiles"]["paper"]["keypoints"])
    for s in sets:  # a typo fails when the stage validates the copy (unknown keys are errors)
        key, text = s.split("=", 1)
        value = yaml.safe_load(text)
        for k in reversed(key.split(".")):
            value = {k: value}
        p["keypoints"] = _deep_merge(p["keypoints"], value)
    dst.write_text(yaml.safe_dump(p, sort_keys=False))
    return dst


def check(n: int = 2000, seed: int = 0) -> None:
    """Warp's closest faces against Open3D's on the template, bent, with points near it."""
    from tiebot.cloth.template import load_template

    tpl = load_template(Path("data/templates/tie.ply"))
    rng = np.random.default_rng(seed)
    v = tpl.vertices.copy()
    v[:, 2] += 0.05 * np.sin(8 * v[:, 0])
    pts = v[rng.integers(len(v), size=n)] + rng.normal(0, 0.004, (n, 3))
    f1, b1 = warp_closest_faces(v, tpl.faces, pts)
    f0, b0 = _open3d_closest_faces(v, tpl.faces, pts)
    p0 = np.einsum("nc,ncd->nd", b0, v[tpl.faces[f0]])
    p1 = np.einsum("nc,ncd->nd", b1, v[tpl.faces[f1]])
    print(f"closest faces: same face {np.mean(f0 == f1):.4f}; closest point apart: max {np.abs(p0 - p1).max():.2e} m")
    # The UV transfer's rays: down onto the flat material (as tiebot.cloth.material casts them).
    flat = np.c_[tpl.uv, np.zeros(len(tpl.uv))]
    rays = np.zeros((n, 6))
    rays[:, :2] = rng.uniform(tpl.uv.min(0) - 0.01, tpl.uv.max(0) + 0.01, (n, 2))
    rays[:, 2], rays[:, 5] = 1.0, -1.0
    f0, b0 = _open3d_cast_first_hits(flat, tpl.faces, rays)
    f1, b1 = warp_cast_first_hits(flat, tpl.faces, rays)
    hit = (f0 >= 0) & (f1 >= 0)
    q0 = np.einsum("nc,ncd->nd", b0[hit], flat[tpl.faces[f0[hit]]])
    q1 = np.einsum("nc,ncd->nd", b1[hit], flat[tpl.faces[f1[hit]]])
    print(f"first hits: same miss/hit {np.mean((f0 >= 0) == (f1 >= 0)):.4f}, same face {np.mean(f0[hit] == f1[hit]):.4f}; "
          f"hit point apart: max {np.abs(q0 - q1).max():.2e} (uv)")


if __name__ == "__main__":
    if "--check" in sys.argv:
        check()
        sys.exit(0)
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("stage", choices=["keypoints", "keypoint_table"])
    ap.add_argument("--set", nargs="*", default=[], dest="sets")
    a, rest = ap.parse_known_args()  # the rest goes to the stage: --cases, --models, --reports, ...
    out = Path(os.environ.get("OUT", "/tmp"))
    params = paper_params(Path("params.yaml"), out / "params_kp_paper.yaml", a.sets)
    from tiebot.cli import main

    argv = [a.stage, "--params", str(params), *rest]
    sys.exit(main(argv))
