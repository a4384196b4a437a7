"""Stage ``keypoints``: the initial oriented-keypoint detector and its per-frame predictions.

Trains the detector on shapes simulated near the knot demonstration's first-frame shape
(:meth:`~tiebot.real2sim.keypoint_retrain.KeypointTrainer.train_near` from scratch) and
writes ``<models>/initial.pt``. Until the automatic initial alignment of ``mesh_sequence``
exists, the first-frame shape is the demo's true mesh carried over to the template through
the material coordinates (UV). Then runs the detector on every frame of each tie case's
segmented cloud and writes ``<out>/<case>.mcap`` (colour, depth, camera pose, the segmented
points and ``/tie/keypoints``, (5, 4, 4) poses in ``world``), ``<reports>/keypoints/<case>.csv``
(errors per frame where the demo has ground truth), ``<case>.png`` (keypoints drawn over the
frames: z axis blue, x axis green, as in the paper's figures), ``training.csv`` (the loss
curve) and ``<reports>/metrics/keypoints.json``.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
from tqdm import tqdm

from tiebot.cloth.template import ClothTemplate, load_template
from tiebot.config import Config
from tiebot.eval.keypoints import pose_errors, true_keypoint_poses
from tiebot.eval.truth import demo_template, true_shape
from tiebot.io.atomic import write_text
from tiebot.io.recording import Frame, Recording, RecordingError, RecordingWriter, read_recording
from tiebot.nets.keypoint_train import save_checkpoint
from tiebot.perception.hand import frame_hand
from tiebot.perception.keypoints import KeypointDetector, KeypointError
from tiebot.real2sim.keypoint_retrain import KeypointTrainer
from tiebot.render.camera import PinholeCamera, frame_camera
from tiebot.render.views import KEYPOINT_COLORS, closeups, contact_sheet, write_png

log = logging.getLogger(__name__)

TIE_CASES = ("knot", "flip", "ring_lift", "fold")
Z_COLOR, X_COLOR = (40, 60, 255), (40, 200, 40)


def draw_keypoints(img: np.ndarray, cam: PinholeCamera, poses: np.ndarray, axis: float = 0.06, truth: np.ndarray | None = None) -> np.ndarray:
    """Keypoints as coloured dots with their z (blue) and x (green) axes, ``axis`` m long;
    true positions (if given) as hollow circles."""
    out = img.copy()
    for k, pose in enumerate(poses):
        uv, z = cam.project(np.stack([pose[:3, 3], pose[:3, 3] + axis * pose[:3, 2], pose[:3, 3] + axis * pose[:3, 0]]))
        if (z <= 0).any():
            continue
        p, pz, px = (tuple(int(round(c)) for c in q) for q in uv)
        cv2.arrowedLine(out, p, pz, Z_COLOR, 2, cv2.LINE_AA, tipLength=0.2)
        cv2.arrowedLine(out, p, px, X_COLOR, 2, cv2.LINE_AA, tipLength=0.2)
        cv2.circle(out, p, 6, KEYPOINT_COLORS[k % len(KEYPOINT_COLORS)], -1, cv2.LINE_AA)
        cv2.circle(out, p, 6, (0, 0, 0), 1, cv2.LINE_AA)
    if truth is not None:
        uv, z = cam.project(truth[:, :3, 3])
        for k, ((u, v), d) in enumerate(zip(uv, z)):
            if d > 0:
                cv2.circle(out, (int(round(u)), int(round(v))), 10, KEYPOINT_COLORS[k % len(KEYPOINT_COLORS)], 2, cv2.LINE_AA)
    return out


def keypoint_view(frame: Frame, cam: PinholeCamera, poses: np.ndarray, truth: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`draw_keypoints` over the frame, and the pixels (N, 2) a close-up must hold (the
    tie's mask and the keypoints), for :func:`tiebot.render.views.closeups`."""
    img = draw_keypoints(frame.color, cam, poses, truth=truth)
    pix = [cam.project(poses[:, :3, 3])[0]]
    if truth is not None:
        pix.append(cam.project(truth[:, :3, 3])[0])
    if frame.mask is not None and frame.mask.any():
        rows, cols = np.nonzero(frame.mask)
        pix.append(np.c_[cols, rows])
    return img, np.concatenate(pix)


def frame_cloud(rec: Recording, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Segmented points (N, 3) and colours (N, 3) in [0, 1] of frame ``index``."""
    f = rec.frames[index]
    if f.points is None or f.point_colors is None:
        raise RecordingError(f"{rec.path}: topic '/tie/points', frame {index}: no segmented cloud (run the segment stage)")
    return f.points.astype(np.float64), f.point_colors.astype(np.float64) / 255.0


def _hand(cfg: Config, rec: Recording, f: Frame) -> tuple[np.ndarray, np.ndarray]:
    """Frame ``f``'s hand points and colours (``keypoints.net.hand``), by the hand term's rule."""
    try:
        return frame_hand(rec.calibration, f, cfg.mesh_sequence.hfm.hand)
    except ValueError as e:
        raise RecordingError(f"{rec.path}: {e}") from e


def recording_camera(rec: Recording) -> PinholeCamera:
    return frame_camera(rec.calibration, rec.frames[0])


def predict_recording(cfg: Config, detector: KeypointDetector, tpl: ClothTemplate, seg_path: Path, demo_path: Path | None,
                      out_path: Path, report_dir: Path) -> dict:
    """Keypoints in every frame of one segmented recording; returns its summary metrics."""
    rec = read_recording(seg_path)
    case = seg_path.stem
    truth = read_recording(demo_path) if demo_path is not None and demo_path.is_file() else None
    truth_tpl = demo_template(cfg, truth) if truth is not None else None
    kp_uv = tpl.uv[tpl.keypoints]
    rows, tiles = [], []
    sheet = set(np.linspace(0, len(rec) - 1, min(8, len(rec))).round().astype(int))
    with RecordingWriter(out_path, rec.calibration, metadata=dict(rec.metadata)) as out:
        for f in tqdm(rec.frames, desc=f"keypoints {case}", leave=False):
            t0 = time.perf_counter()
            row: dict = {"frame": f.index}
            pts, col = frame_cloud(rec, f.index)
            hand = _hand(cfg, rec, f) if detector.net_params.hand else None
            try:
                kp, _ = detector.predict(pts, col, hand=hand)
                poses, row["flag"] = kp.poses, ""
            except KeypointError as e:
                poses, row["flag"] = None, str(e)
                log.warning("%s: frame %d: %s", seg_path, f.index, e)
            row["runtime_s"] = time.perf_counter() - t0
            true = true_keypoint_poses(truth_tpl, truth.frames[f.index].mesh_gt[0], kp_uv) if truth is not None else None
            if poses is not None and true is not None:
                row.update({f"{k}_err": float(v.mean()) for k, v in pose_errors(poses, true).items()})
            rows.append(row)
            out.write(Frame(index=f.index, t_ns=f.t_ns, color=f.color, depth=f.depth, camera_pose=f.camera_pose,
                            points=f.points, point_colors=f.point_colors, keypoints=poses))
            if f.index in sheet and poses is not None:
                tiles.append((*keypoint_view(f, frame_camera(rec.calibration, f), poses, true), f"{case} frame {f.index}"))
    table = pd.DataFrame(rows)
    write_text(report_dir / "keypoints" / f"{case}.csv", table.to_csv(index=False, float_format="%.6g"))
    if tiles:
        write_png(report_dir / "keypoints" / f"{case}.png", contact_sheet(closeups(tiles, shared_window=False), 4))
    summary = {"frames": len(rec), "flagged": int((table["flag"] != "").sum()),
               "runtime_s_per_frame_median": round(float(table["runtime_s"].median()), 4)}
    for k in ("position", "z", "x"):
        if f"{k}_err" in table:
            summary[f"{k}_err_mean"] = round(float(table[f"{k}_err"].mean()), 4)
    return summary


def run(
    cfg: Config,
    template_dir: Path = Path("data/templates"),
    demo_dir: Path = Path("data/demo"),
    segment_dir: Path = Path("data/segment"),
    model_dir: Path = Path("models/keypoints"),
    out_dir: Path = Path("data/keypoints"),
    report_dir: Path = Path("reports"),
    cases: tuple[str, ...] | None = None,
) -> dict:
    """Train the initial detector and predict keypoints in every frame of the tie cases.

    Returns:
        Metrics, as written to ``<report_dir>/metrics/keypoints.json``.
    """
    template_dir, demo_dir, segment_dir, model_dir, out_dir, report_dir = map(
        Path, (template_dir, demo_dir, segment_dir, model_dir, out_dir, report_dir)
    )
    tpl = load_template(template_dir / "tie.ply")
    knot_path = demo_dir / "knot.mcap"
    if not knot_path.is_file():
        raise RecordingError(f"{knot_path}: not found; the initial detector trains near the knot demo's first frame (run `dvc repro demo`)")
    truth = read_recording(knot_path)
    start = true_shape(demo_template(cfg, truth), truth, 0, tpl)
    model_path = model_dir / "initial.pt"
    with KeypointTrainer(cfg, tpl, recording_camera(truth)) as trainer:
        net, report = trainer.train_near(start, seed=cfg.seed)
    save_checkpoint(model_path, net, cfg.keypoints.net, {"trained_near": "knot frame 0", **report.provenance()})
    write_text(report_dir / "keypoints" / "training.csv", pd.DataFrame(report.history).to_csv(index_label="step", float_format="%.6g"))
    detector = KeypointDetector(net, cfg.keypoints.net, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=tpl.keypoint_arclength())
    metrics: dict = {"initial_training": report.summary()}
    names = [c for c in (cases or cfg.demo.cases) if c in TIE_CASES]
    for case in names:
        seg = segment_dir / f"{case}.mcap"
        if not seg.is_file():
            raise RecordingError(f"{seg}: not found (run `dvc repro segment`)")
        metrics[case] = predict_recording(cfg, detector, tpl, seg, demo_dir / f"{case}.mcap", out_dir / f"{case}.mcap", report_dir)
        log.info("keypoints %s: %s", case, metrics[case])
    write_text(report_dir / "metrics" / "keypoints.json", json.dumps(metrics, indent=2) + "\n")
    return metrics
