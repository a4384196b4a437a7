"""PROTOTYPE, not used by the pipeline: is Table 3's position error a spread peak or a whole
keypoint in the wrong place?

On Table 3's own Iterative checkpoints (models/keypoints/table3/iterative_<t>.pt) and test clouds,
decode as the pipeline does (``base``) and mode-seeking (``mode<r>``: only the top points within
``r`` m of the top point with the most probability within ``r``), and print the errors and,
per frame, each predicted keypoint's distance to every true keypoint.

    python scripts/prototypes/decode_modes.py

Measured 2026-12-16 at 88cc561 (2-core CPU, 6 s): position base 0.0495 m, mode 2 / 3 / 5 cm
0.0556 / 0.0516 / 0.0499 m, z and x within 1.5°. The narrow tip (keypoint 4) lies 2.4 cm
(frame 58) and 6 cm (frame 78) from the *true keypoint 2*, in the knot: the whole peak is there.

``chord``: the pipeline's decoding with each keypoint's x (and y) flipped to agree with the chord
between its neighbours' decoded positions (k-1 to k+1). Measured 2026-12-16: x 32.40 -> 32.00 deg
(docs/keypoints.md); in the knot the true x disagrees with the true chord in 4 of 20 keypoints.

``geom<r>``: z from the cloud itself (the smallest principal axis of the segmented points
within ``r`` of the decoded keypoint, signed as the net's z), x the net's made orthogonal to
it; ``geompca<r>`` also takes x from the largest principal axis (signed as the net's);
``_truepos``: the same around the true keypoint (the floor of geometry alone). Measured
2026-12-17 (z / x, deg; base 20.87 / 32.40): geom 1 / 1.5 / 2 / 3 cm 27.8 / 30.3 / 30.1 / 30.4
and 32.3 / 31.1 / 30.6 / 31.5; geompca x 47-54; at the true position z 20.0-23.4. Per keypoint
(1.5 cm): 0 and 1, on flat cloth, 4.4 -> 2.1 and 1.4 -> 0.2 deg z, but 2, 3, 4, in the knot,
18.4 -> 31.0, 31.4 -> 44.1, 48.7 -> 74.3 (the ball takes in other layers and the hand's edge of
the cloud). Not adopted.
"""

from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from tiebot.cloth.keypoint_frames import orthonormal_frame
from tiebot.cloth.template import load_template
from tiebot.config import load
from tiebot.eval.keypoints import pose_errors, true_keypoint_poses
from tiebot.eval.truth import demo_template
from tiebot.io.recording import read_recording
from tiebot.nets.keypoint_train import load_checkpoint
from tiebot.perception.keypoints import KeypointDetector
from tiebot.stages.keypoint_table import test_frames
from tiebot.stages.keypoints import frame_cloud

from proto_common import tie_arc  # noqa: E402 (this folder is first on sys.path when run as a script)


def decode_mode(points, prob, normal, direction, params, radius):
    """Poses (K, 4, 4) from the top points near the densest top point of each keypoint."""
    n, k = prob.shape
    top = max(1, int(round(params.top_share * n)))
    poses = np.tile(np.eye(4), (k, 1, 1))
    for j in range(k):
        idx = np.argpartition(-prob[:, j], top - 1)[:top]
        tops = points[idx]
        tree = cKDTree(tops)
        mass = np.array([prob[idx[tree.query_ball_point(p, radius)], j].sum() for p in tops])
        keep = idx[np.linalg.norm(tops - tops[np.argmax(mass)], axis=1) < radius]
        w = prob[keep, j] / prob[keep, j].sum()
        a = prob[keep, j] ** params.axis_power
        a = a / a.sum()
        poses[j, :3, :3] = orthonormal_frame(a @ normal[keep], a @ direction[keep])
        poses[j, :3, 3] = w @ points[keep]
    return poses


def chord_sign(poses):
    """``poses`` (K, 4, 4) with x and y negated where x points against the chord p[k+1] - p[k-1]."""
    p, out = poses[:, :3, 3], poses.copy()
    for k in range(len(p)):
        chord = p[min(k + 1, len(p) - 1)] - p[max(k - 1, 0)]
        if poses[k, :3, 0] @ chord < 0:
            out[k, :3, :2] = -poses[k, :3, :2]  # z kept: still right-handed
    return out


def geometric_axes(poses, cloud, radius, pca_x=False, at=None):
    """``poses`` (K, 4, 4) with z replaced by the normal of the cloud points (N, 3) within
    ``radius`` of each keypoint (the smallest principal axis, signed as the net's z) and x by
    the net's x in the plane normal to it (``pca_x``: the largest principal axis, signed as the
    net's x). ``at`` (K, 3): take the points around these positions instead (an oracle of the
    position, to see the floor of the axes alone)."""
    out, tree = poses.copy(), cKDTree(cloud)
    centres = poses[:, :3, 3] if at is None else at
    for k, c in enumerate(centres):
        idx = tree.query_ball_point(c, radius)
        if len(idx) < 5:
            continue
        q = cloud[idx] - cloud[idx].mean(0)
        _, _, vt = np.linalg.svd(q, full_matrices=False)
        z = vt[2] * np.sign(vt[2] @ poses[k, :3, 2] or 1.0)
        x = poses[k, :3, 0] if not pca_x else vt[0] * np.sign(vt[0] @ poses[k, :3, 0] or 1.0)
        out[k, :3, :3] = orthonormal_frame(z, x)
    return out


def table3_test_set(cfg):
    """Table 3's test frames as keypoint_table scores them: (frame, (points, colours), true
    keypoint poses (5, 4, 4)) for each of ``keypoints.eval.frames`` frames of its case."""
    ev = cfg.keypoints.eval
    tpl = load_template(Path("data/templates/tie.ply"))
    truth, seg = read_recording(f"data/demo/{ev.case}.mcap"), read_recording(f"data/segment/{ev.case}.mcap")
    ttpl = demo_template(cfg, truth)
    for t in test_frames(len(truth), ev.frames):
        yield t, frame_cloud(seg, t), true_keypoint_poses(ttpl, truth.frames[t].mesh_gt[0], tpl.uv[tpl.keypoints])


def main() -> None:
    cfg = load("params.yaml")
    rows = []
    for t, (cloud, colours), true in table3_test_set(cfg):
        net, _, _ = load_checkpoint(Path(f"models/keypoints/table3/iterative_{t:04d}.pt"))
        kp, arr = KeypointDetector(net, cfg.keypoints.net, cfg.keypoints.decode, keypoint_arc=tie_arc()).predict(cloud, colours)
        variants = {"base": kp.poses, "chord": chord_sign(kp.poses)}
        for r in (0.01, 0.015, 0.02, 0.03):
            variants[f"geom{r}"] = geometric_axes(kp.poses, cloud, r)
            variants[f"geompca{r}"] = geometric_axes(kp.poses, cloud, r, pca_x=True)
            variants[f"geom{r}_truepos"] = geometric_axes(kp.poses, cloud, r, at=true[:, :3, 3])
        for r in (0.02, 0.03, 0.05):
            variants[f"mode{r}"] = decode_mode(arr["points"], arr["prob"], arr["normal"], arr["direction"], cfg.keypoints.decode, r)
        for name, poses in variants.items():
            e = pose_errors(poses, true)
            rows += [dict(variant=name, frame=t, keypoint=k, **{m: float(x[k]) for m, x in e.items()}) for k in range(len(true))]
        d = np.linalg.norm(kp.poses[:, None, :3, 3] - true[None, :, :3, 3], axis=2)
        print(f"frame {t}: distance (m) of predicted keypoint k (rows) to true keypoint j (columns)\n{d.round(3)}")
    df = pd.DataFrame(rows)
    pd.set_option("display.width", 200)
    print(df.groupby("variant")[["position", "z", "x"]].mean())
    print(df[df.variant.isin(["base", "geom0.015", "geom0.015_truepos"])].pivot_table(index="keypoint", columns="variant", values=["z", "x"]).round(1))


if __name__ == "__main__":
    main()
