"""Stage ``keypoint_table``: the paper's Table 3 (iterative vs random-sample training) and tie1.

Held-out test shapes: ``keypoints.eval.frames`` frames evenly spaced along the demonstration
``keypoints.eval.case`` (after frame 0), each seen as the segment stage's cloud (hands,
self-occlusion, segmentation errors included) with the demo's true mesh as the answer.

* **Iterative** (ours, as in TieBot): the initial detector, then for each test frame t a
  warm-started retrain on shapes simulated near the shape of frame t-1, as Real2Sim does when
  its estimate drifts. Until ``mesh_sequence`` estimates that shape, the true mesh of t-1
  (carried over to the template by UV) stands in for it.
* **RS**: the initial detector trained further on ``keypoints.data.rs_shapes`` random shapes
  of the initial tie (larger moves, ``rs_scale``), with as many optimiser steps as all the
  iterative retrains took: both start from the same model and spend the same training.
* **Initial**: the initial detector without retraining, for reference.
* **… + track**: each of them with the keypoints out of view (under a hand or another layer)
  taken from the shape of frame t-1 and moved with the hand that holds them, by HFM's rules
  (:mod:`tiebot.real2sim.keypoint_track`); the keypoints in view keep the detection. The shape
  of t-1 and the hand's held set before it are the true ones here, as for the retrain, so these
  rows are what tracking gives with an exact estimate (HFM's own estimate is worse on the knot:
  docs/keypoints.md, "Tracking the keypoints out of view").

Both are also run on the real tie1 clouds (``keypoints.eval.real``), against the keypoints
of the authors' meshes (:mod:`tiebot.eval.real_keypoints`).

Writes the retrained detectors to ``<models>/table3/`` (``iterative_<frame>.pt``, ``rs.pt``),
``<reports>/table3/`` (``table3.md``, ``table3.csv``, ``frames.csv``, ``table3.png``,
``real_tie1.csv``, ``real_tie1.png``) and ``<reports>/metrics/keypoint_table.json``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from tiebot.cloth.template import ClothTemplate, load_template
from tiebot.config import Config
from tiebot.eval.keypoints import pose_errors, true_keypoint_poses
from tiebot.eval.truth import demo_template, true_shape
from tiebot.io.atomic import write_text
from tiebot.io.recording import Recording, RecordingError, read_recording
from tiebot.nets.keypoint_train import load_checkpoint, save_checkpoint
from tiebot.perception.hand import FrameHands, frame_hand
from tiebot.perception.keypoints import KeypointDetector
from tiebot.real2sim.keypoint_retrain import KeypointTrainer
from tiebot.real2sim.keypoint_track import DETECTED, TrackedKeypoints, held_sets, track_keypoints
from tiebot.render.camera import PinholeCamera, frame_camera
from tiebot.render.views import closeups, contact_sheet, write_png
from tiebot.stages.keypoints import frame_cloud, keypoint_view, recording_camera

PAPER = {"Iterative": (0.028, 10.68, 14.41), "RS": (0.183, 49.0, 68.76)}  # m, deg, deg (paper Table 3)
METHODS = ["Iterative", "RS", "Initial"]
TRACK = " + track"  # the suffix of a method's tracked row


def test_frames(n_frames: int, count: int) -> list[int]:
    """``count`` frames evenly spaced over (0, n_frames - 1]."""
    return sorted({int(round(t)) for t in np.linspace(0, n_frames - 1, count + 1)[1:]})


VISIBLE_WITHIN = 0.01  # m: a true keypoint this close to a cloud point is in view (not under a hand or a layer)


def _detect(detector: KeypointDetector, cloud, hand=None) -> np.ndarray:
    kp, _ = detector.predict(*cloud, hand=hand)
    return kp.poses


def visible_keypoints(points: np.ndarray, true: np.ndarray) -> np.ndarray:
    """(K,) whether each true keypoint (K, 4, 4) lies within ``VISIBLE_WITHIN`` of the cloud."""
    from scipy.spatial import cKDTree

    return cKDTree(points).query(true[:, :3, 3])[0] < VISIBLE_WITHIN


@dataclass
class HeldOutFrames:
    """Table 3's held-out frames of ``keypoints.eval.case``: each frame's segmented cloud
    (points, colours), the hand's points and colours (:func:`tiebot.perception.hand.frame_hand`),
    its true keypoint poses and which of them the cloud sees."""

    template: ClothTemplate
    truth: Recording
    segment: Recording
    truth_template: ClothTemplate
    frames: list[int]
    clouds: dict[int, tuple[np.ndarray, np.ndarray]]
    truths: dict[int, np.ndarray]
    seen: dict[int, np.ndarray]
    hands: dict[int, tuple[np.ndarray, np.ndarray]]


def load_test_set(cfg: Config, template_dir: Path = Path("data/templates"), demo_dir: Path = Path("data/demo"),
                  segment_dir: Path = Path("data/segment")) -> HeldOutFrames:
    """The stage's test frames, clouds and true poses (also for the prototypes that re-decode them)."""
    ev = cfg.keypoints.eval
    tpl = load_template(Path(template_dir) / "tie.ply")
    truth_path, seg_path = Path(demo_dir) / f"{ev.case}.mcap", Path(segment_dir) / f"{ev.case}.mcap"
    for p in (truth_path, seg_path):
        if not p.is_file():
            raise RecordingError(f"{p}: not found (run `dvc repro segment`)")
    truth, seg = read_recording(truth_path), read_recording(seg_path)
    truth_tpl = demo_template(cfg, truth)
    frames = test_frames(len(truth), ev.frames)
    kp_uv = tpl.uv[tpl.keypoints]
    clouds = {t: frame_cloud(seg, t) for t in frames}
    truths = {t: true_keypoint_poses(truth_tpl, truth.frames[t].mesh_gt[0], kp_uv) for t in frames}
    seen = {t: visible_keypoints(clouds[t][0], truths[t]) for t in frames}
    hands = {t: frame_hand(seg.calibration, seg.frames[t], cfg.mesh_sequence.hfm.hand) for t in frames}
    return HeldOutFrames(tpl, truth, seg, truth_tpl, frames, clouds, truths, seen, hands)


def tracker(cfg: Config, test: HeldOutFrames):
    """A function (frame t, detected poses (K, 4, 4)) -> :class:`TrackedKeypoints` for the test
    frames: Y_{t-1} the true shape of t-1 (on the template, by UV), the hand's motion from the
    segmented frames, and the held set HFM's loop would carry into t, run over the true shapes
    of frames 0 .. t-2."""
    hfm, seg, tpl = cfg.mesh_sequence.hfm, test.segment, test.template
    last = max(test.frames)
    seen = FrameHands(seg.calibration, seg.frames, hfm.hand)
    try:
        motions = {t: seen.motion(t) for t in range(1, last + 1)}
    except ValueError as e:
        raise RecordingError(f"{seg.path}: {e}") from e
    shapes = [true_shape(test.truth_template, test.truth, t, tpl) for t in range(last)]
    # One pass of the hand term over frames 1 .. last-1; after[t - 2] is what it holds after t-1.
    after = held_sets(shapes[: last - 1], [motions[u] for u in range(1, last)], hfm, tpl.vertices)
    held = {t: after[t - 2] if t >= 2 else np.zeros(0, np.int64) for t in test.frames}

    def track(t: int, detected: np.ndarray) -> TrackedKeypoints:
        return track_keypoints(detected, shapes[t - 1], tpl, test.clouds[t][0], motions[t], hfm, held[t])

    return track


def table_markdown(summary: pd.DataFrame, case: str, frames: list[int], visible: pd.DataFrame | None = None) -> str:
    lines = [
        "# Table 3: oriented keypoint detection, iterative vs random-sample training",
        "",
        f"Held-out true shapes: frames {frames} of the `{case}` demonstration (segmented clouds); "
        "mean over frames and the 5 keypoints. Generated by `dvc repro keypoint_table`.",
        "",
        "| method | position error (m) | z-axis error (°) | x-axis error (°) | paper: position | paper: z | paper: x |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in summary.iterrows():
        p = PAPER.get(name, ("–", "–", "–"))  # the paper has no tracked rows
        lines.append(f"| {name} | {r.position:.4f} | {r.z:.2f} | {r.x:.2f} | {p[0]} | {p[1]} | {p[2]} |")
    if visible is not None:
        lines += ["", f"Keypoints in view only ({int(visible['count'].iloc[0])} of {5 * len(frames)}: the true keypoint within "
                  f"{100 * VISIBLE_WITHIN:.0f} cm of a cloud point; the others are under a hand or another layer). A breakdown, "
                  "not the target: the target is on all keypoints.", "",
                  "| method | position error (m) | z-axis error (°) | x-axis error (°) |", "|---|---|---|---|"]
        for name, r in visible.iterrows():
            lines.append(f"| {name} | {r.position:.4f} | {r.z:.2f} | {r.x:.2f} |")
    lines += [
        "",
        f"*{TRACK.strip()}*: the keypoints out of view (no vertex of their region seen at t-1 nor at t) taken from the shape of",
        "frame t-1 and moved with the hand that holds them (HFM's hand term), the others detected. The shape of t-1 is the",
        "true one here (as for the retrain), so these rows are tracking with an exact estimate; not in the paper.",
        "",
        "The paper's units are its simulator's (its real tie1 data measures 0.2469 m per unit, so its",
        "0.028 would be about 0.007 m if it used the same units; it does not say). Angles compare directly.",
        "",
    ]
    return "\n".join(lines)


def write_tie1(cfg: Config, res, out: Path) -> dict:
    """``real_tie1.csv`` and ``real_tie1.png`` (the detector with the lowest position error);
    returns the means per detector."""
    best = res.means["position"].idxmin()
    cam = PinholeCamera.from_config(cfg.camera)
    tiles = []
    for _, r in res.table[res.table.method == best].iterrows():
        tiles.append((*keypoint_view(res.views[r["frame"]], cam, r["_poses"], r["_true"]), f"tie1 {r['frame']} ({best}): {100 * r['position']:.1f} cm"))
    write_text(out / "real_tie1.csv", res.table.drop(columns=["_poses", "_true"]).to_csv(index=False, float_format="%.6g"))
    write_png(out / "real_tie1.png", contact_sheet(closeups(tiles, shared_window=False), 4))
    return {"figure_method": best, **{m: {k: round(float(v), 4) for k, v in res.means.loc[m].items()} for m in res.means.index}}


def run(
    cfg: Config,
    template_dir: Path = Path("data/templates"),
    demo_dir: Path = Path("data/demo"),
    segment_dir: Path = Path("data/segment"),
    model_dir: Path = Path("models/keypoints"),
    report_dir: Path = Path("reports"),
) -> dict:
    """Table 3 on the demonstration, and both detectors on the real tie1 data."""
    model_dir, report_dir = Path(model_dir), Path(report_dir)
    ev = cfg.keypoints.eval
    test = load_test_set(cfg, template_dir, demo_dir, segment_dir)
    tpl, truth, seg, truth_tpl = test.template, test.truth, test.segment, test.truth_template
    frames, clouds, truths, seen = test.frames, test.clouds, test.truths, test.seen
    net, _, _ = load_checkpoint(model_dir / "initial.pt")
    rows, poses, retrains = [], {}, []

    track = tracker(cfg, test)

    def score(method: str, detector: KeypointDetector, t: int) -> None:
        poses[method, t] = _detect(detector, clouds[t], test.hands[t])
        tracked = track(t, poses[method, t])
        poses[method + TRACK, t] = tracked.poses
        for name, source in ((method, [DETECTED] * len(seen[t])), (method + TRACK, tracked.source)):
            err = pose_errors(poses[name, t], truths[t])
            for k in range(len(seen[t])):
                rows.append({"method": name, "frame": t, "keypoint": k, "visible": bool(seen[t][k]), "source": source[k],
                             **{n: float(e[k]) for n, e in err.items()}})

    with KeypointTrainer(cfg, tpl, recording_camera(truth)) as trainer:
        initial = trainer.detector(net)
        current = net
        for i, t in enumerate(frames):
            # Trained near frame t-1's shape, then tested on frame t: never on its own test shape.
            current, rep = trainer.train_near(true_shape(truth_tpl, truth, t - 1, tpl), seed=cfg.seed + 1 + i, net=current)
            retrains.append(rep.summary() | {"frame": t})
            save_checkpoint(model_dir / "table3" / f"iterative_{t:04d}.pt", current, cfg.keypoints.net,
                            {"method": "Iterative", "trained_near_frame": t - 1, "case": ev.case, **rep.provenance()})
            score("Iterative", trainer.detector(current), t)
        steps = sum(r["steps"] for r in retrains)
        rs_net, rs_rep = trainer.train_random(true_shape(truth_tpl, truth, 0, tpl), seed=cfg.seed + 100, steps=steps, net=net)
        save_checkpoint(model_dir / "table3" / "rs.pt", rs_net, cfg.keypoints.net, {"method": "RS", "case": ev.case, **rs_rep.provenance()})
        rs = trainer.detector(rs_net)
        for t in frames:
            score("RS", rs, t)
            score("Initial", initial, t)
        real = None
        if ev.real:
            from tiebot.eval.real_keypoints import evaluate_tie1

            real = evaluate_tie1(cfg, Path(ev.real), {"Initial": initial, "RS": rs, "Iterative (last)": trainer.detector(current)})
    per_keypoint = pd.DataFrame(rows)
    per_frame = per_keypoint.groupby(["method", "frame"], as_index=False)[["position", "z", "x"]].mean()
    order = METHODS + [m + TRACK for m in METHODS]
    summary = per_keypoint.groupby("method")[["position", "z", "x"]].mean().loc[order]
    vis = per_keypoint[per_keypoint.visible]
    visible = vis.groupby("method")[["position", "z", "x"]].mean().loc[order].assign(count=vis.groupby("method").size().loc[order])
    out = report_dir / "table3"
    write_text(out / "frames.csv", per_keypoint.to_csv(index=False, float_format="%.6g"))
    write_text(out / "table3.csv", summary.to_csv(float_format="%.6g"))
    write_text(out / "table3.md", table_markdown(summary, ev.case, frames, visible))
    tiles = []
    for t in frames:
        f = seg.frames[t]
        cam = frame_camera(seg.calibration, f)
        for m in ("Iterative", "Iterative" + TRACK, "RS"):
            r = per_frame[(per_frame.method == m) & (per_frame.frame == t)].iloc[0]
            tiles.append((*keypoint_view(f, cam, poses[m, t], truths[t]), f"{m} frame {t}: {100 * r.position:.1f} cm, z {r.z:.0f}, x {r.x:.0f} deg"))
    write_png(out / "table3.png", contact_sheet(closeups(tiles, shared_window=False), 3))
    if real is not None:
        real = write_tie1(cfg, real, out)
    metrics = {
        "case": ev.case,
        "frames": frames,
        **{m: {k: round(float(summary.loc[m, k]), 4) for k in ("position", "z", "x")} for m in order},
        "visible_only": {m: {k: round(float(visible.loc[m, k]), 4) for k in ("position", "z", "x", "count")} for m in order},
        "retrains": retrains,
        "retrain_s_median": round(float(np.median([r["total_s"] for r in retrains])), 2),
        "rs_training": rs_rep.summary(),
        "real_tie1": real,
    }
    write_text(report_dir / "metrics" / "keypoint_table.json", json.dumps(metrics, indent=2) + "\n")
    return metrics
