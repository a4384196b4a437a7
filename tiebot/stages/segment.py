"""Stage ``segment``: the tie's mask and segmented point cloud in every frame.

Reads ``<in>/<case>.mcap`` (the recording contract), segments every frame with the segmenter
of ``cfg.segment.method`` (see :mod:`tiebot.perception.segment`) and writes
``<out>/<case>.mcap``: colour, depth, camera pose, ``/tie/mask`` and ``/tie/points`` (world,
with colours) per frame, the input's metadata, and a ``segment`` record whose ``flags`` name
the frames with no tie found and why. Where the recording has ground truth (``/tie/mask_gt``)
the mask IoU is measured. Also writes ``<reports>/segment/<case>.csv`` (per frame),
``<reports>/segment/<case>.png`` (mask overlays) and ``<reports>/metrics/segment.json``.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from tiebot.config import Config
from tiebot.eval.perception import mask_iou
from tiebot.io.atomic import write_text
from tiebot.io.recording import Frame, RecordingWriter, read_recording
from tiebot.perception.segment import make_segmenter
from tiebot.render.camera import frame_camera
from tiebot.render.views import caption, contact_sheet, write_png

log = logging.getLogger(__name__)

TRUE_POSITIVE, FALSE_POSITIVE, FALSE_NEGATIVE = (40, 200, 40), (255, 40, 40), (40, 90, 255)


def overlay(color: np.ndarray, mask: np.ndarray, truth: np.ndarray | None) -> np.ndarray:
    """The frame dimmed, with the mask tinted: green = right, red = extra, blue = missed."""
    out = (color.astype(np.float32) * 0.55).astype(np.uint8)
    tint = lambda m, c: np.clip(0.35 * color[m] + 0.65 * np.array(c), 0, 255).astype(np.uint8)  # noqa: E731
    if truth is None:
        out[mask] = tint(mask, TRUE_POSITIVE)
        return out
    for m, c in ((mask & truth, TRUE_POSITIVE), (mask & ~truth, FALSE_POSITIVE), (~mask & truth, FALSE_NEGATIVE)):
        out[m] = tint(m, c)
    return out


def segment_recording(cfg: Config, path: Path, out_path: Path, report_dir: Path) -> dict:
    """Segment one recording; returns its summary metrics."""
    rec = read_recording(path)
    case = path.stem
    segmenter = make_segmenter(cfg.segment, rec.calibration, cfg.seed, str(path))
    rows, tiles, flags = [], [], {}
    sheet_frames = set(np.linspace(0, len(rec) - 1, min(12, len(rec))).round().astype(int))
    step = cfg.segment.sample_every
    meta = {k: v for k, v in rec.metadata.items()}
    with RecordingWriter(out_path, rec.calibration, metadata=meta) as out:
        for f in tqdm(rec.frames, desc=f"segment {case}", leave=False):
            t0 = time.perf_counter()
            res = segmenter.segment(f)
            seconds = time.perf_counter() - t0
            grid = np.zeros_like(res.mask)
            grid[::step, ::step] = True
            pts, rc = frame_camera(rec.calibration, f).backproject(f.depth, res.mask & grid)
            out.write(
                Frame(
                    index=f.index,
                    t_ns=f.t_ns,
                    color=f.color,
                    depth=f.depth,
                    camera_pose=f.camera_pose,
                    mask=res.mask,
                    points=pts.astype(np.float32),
                    point_colors=f.color[rc[:, 0], rc[:, 1]],
                )
            )
            if res.flag:
                flags[str(f.index)] = res.flag
                log.warning("%s: frame %d flagged: %s", path, f.index, res.flag)
            iou = mask_iou(res.mask, f.mask_gt) if f.mask_gt is not None else np.nan
            rows.append(
                {
                    "frame": f.index,
                    "tie_pixels": int(res.mask.sum()),
                    "true_pixels": int(f.mask_gt.sum()) if f.mask_gt is not None else -1,
                    "iou": iou,
                    "points": len(pts),
                    "runtime_s": seconds,
                    "flag": res.flag or "",
                }
            )
            if f.index in sheet_frames:
                label = f"{case} frame {f.index}" + (f": IoU {iou:.3f}" if np.isfinite(iou) else "")
                tiles.append(caption(overlay(f.color, res.mask, f.mask_gt), label + (" FLAGGED" if res.flag else "")))
        out.add_metadata("segment", {"method": cfg.segment.method, "flags": json.dumps(flags)})
    table = pd.DataFrame(rows)
    csv = report_dir / "segment" / f"{case}.csv"
    write_text(csv, table.to_csv(index=False, float_format="%.6g"))
    write_png(report_dir / "segment" / f"{case}.png", contact_sheet(tiles, 4)[::2, ::2])
    ious = table["iou"].to_numpy(float)
    has_truth = bool(np.isfinite(ious).any())
    return {
        "frames": len(rec),
        "flagged": len(flags),
        "mean_iou": round(float(np.nanmean(ious)), 4) if has_truth else None,
        "min_iou": round(float(np.nanmin(ious)), 4) if has_truth else None,
        "worst_frame": int(table["frame"][np.nanargmin(ious)]) if has_truth else None,
        "runtime_s_per_frame_median": round(float(table["runtime_s"].median()), 4),
    }


def run(
    cfg: Config,
    in_dir: Path = Path("data/demo"),
    out_dir: Path = Path("data/segment"),
    report_dir: Path = Path("reports"),
    cases: tuple[str, ...] | None = None,
) -> dict:
    """Segment the recordings ``<in_dir>/<case>.mcap`` of ``cases`` (default: ``cfg.demo.cases``).

    Returns:
        Per-case metrics and their frame-weighted means, as in ``<report_dir>/metrics/segment.json``.

    Raises:
        SegmentationError: the tie is not found in a recording's first frame (the message
            says how to give a prompt), or the segmenter cannot be built.
        RecordingError: an input recording is missing or broken.
    """
    in_dir, out_dir, report_dir = Path(in_dir), Path(out_dir), Path(report_dir)
    metrics: dict[str, dict] = {}
    for case in cases or cfg.demo.cases:
        metrics[case] = segment_recording(cfg, in_dir / f"{case}.mcap", out_dir / f"{case}.mcap", report_dir)
        log.info("segment %s: %s", case, metrics[case])
    per = [m for m in metrics.values() if m["mean_iou"] is not None]
    if per:
        n = sum(m["frames"] for m in per)
        metrics["_all"] = {
            "mean_iou": round(sum(m["mean_iou"] * m["frames"] for m in per) / n, 4),
            "min_iou": min(m["min_iou"] for m in per),
            "runtime_s_per_frame_median": float(np.median([m["runtime_s_per_frame_median"] for m in per])),
        }
    write_text(report_dir / "metrics" / "segment.json", json.dumps(metrics, indent=2) + "\n")
    return metrics
