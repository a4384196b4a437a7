"""Stage ``match``: 2-D matches between consecutive frames and their 3-D point pairs.

Reads ``<segment>/<case>.mcap`` (frames with tie masks) and, for ground truth,
``<demo>/<case>.mcap``. For each pair (t-1, t) the matcher of ``cfg.match.method`` proposes
pixel pairs (see :mod:`tiebot.perception.match`), which are filtered and lifted to world
points. Writes ``<out>/<case>.mcap`` (colour, depth, pose, mask, ``/tie/matches`` on every
frame t ≥ 1, and a ``match`` record whose ``flags`` name the pairs without a match and why),
``<reports>/match/<case>.csv`` (per pair: count, precision at 1 cm, runtime),
``<reports>/match/<case>.png`` (match figures) and ``<reports>/metrics/match.json``.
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

from tiebot.cloth.material import MaterialLocator
from tiebot.config import Config
from tiebot.eval.perception import match_errors
from tiebot.eval.truth import demo_template
from tiebot.io.atomic import write_text
from tiebot.io.recording import Frame, Recording, RecordingError, RecordingWriter, read_recording
from tiebot.perception.match import MatchResult, filter_and_lift, make_matcher
from tiebot.render.camera import frame_camera
from tiebot.render.views import write_png

log = logging.getLogger(__name__)

PRECISION_RADIUS = 0.01  # m: a match is right when its 3-D error is below this


def truth_locator(cfg: Config, truth: Recording) -> MaterialLocator | None:
    """UV lookup for a demo recording's true mesh (``None`` without ground truth)."""
    if not truth.frames or truth.frames[0].uv_gt is None or truth.frames[0].mesh_gt is None:
        return None
    tpl = demo_template(cfg, truth)
    return MaterialLocator(tpl.uv, tpl.faces)


def match_figure(f0: Frame, f1: Frame, m0: np.ndarray, m1: np.ndarray, res: MatchResult, text: str, lines: int = 120) -> np.ndarray:
    """Frames t-1 and t side by side, lines joining matches (an even subset), count in the corner."""
    W = f0.color.shape[1]
    img = np.concatenate([f0.color, f1.color], axis=1).copy()
    for m, off in ((m0, 0), (m1, W)):
        edge = cv2.morphologyEx(m.astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)).astype(bool)
        img[:, off : off + W][edge] = (255, 255, 255)
    mt = res.matches
    pick = np.linspace(0, len(mt) - 1, min(lines, len(mt))).round().astype(int) if len(mt) else []
    rng = np.random.default_rng(0)
    for k in pick:
        u0, v0, u1, v1 = mt[k, :4]
        col = tuple(int(c) for c in rng.integers(60, 256, 3))
        cv2.line(img, (int(round(u0)), int(round(v0))), (int(round(u1)) + W, int(round(v1))), col, 1, cv2.LINE_AA)
        cv2.circle(img, (int(round(u0)), int(round(v0))), 2, col, -1)
        cv2.circle(img, (int(round(u1)) + W, int(round(v1))), 2, col, -1)
    cv2.rectangle(img, (0, 0), (12 + 9 * len(text), 26), (255, 255, 255), -1)
    cv2.putText(img, text, (6, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def _flags(rec: Recording, name: str) -> dict[str, str]:
    return json.loads(rec.metadata.get(name, {}).get("flags", "{}"))


def match_recording(cfg: Config, seg_path: Path, demo_path: Path | None, out_path: Path, report_dir: Path) -> dict:
    """Match one segmented recording; returns its summary metrics."""
    rec = read_recording(seg_path)
    case = seg_path.stem
    truth = read_recording(demo_path) if demo_path is not None and demo_path.exists() else None
    if truth is not None and len(truth) != len(rec):
        raise RecordingError(f"{demo_path}: {len(truth)} frames, but {seg_path} has {len(rec)}")
    locator = truth_locator(cfg, truth) if truth is not None else None
    seg_flags = _flags(rec, "segment")
    matcher = make_matcher(cfg.match)
    rows, figs, flags = [], [], {}
    fig_pairs = set(np.linspace(1, len(rec) - 1, min(4, len(rec) - 1)).round().astype(int)) if len(rec) > 1 else set()
    with RecordingWriter(out_path, rec.calibration, metadata=dict(rec.metadata)) as out:
        for k, f in enumerate(tqdm(rec.frames, desc=f"match {case}", leave=False)):
            if f.mask is None:
                raise RecordingError(f"{seg_path}: topic '/tie/mask', frame {f.index}: no mask (run the segment stage first)")
            res, seconds = None, 0.0
            if k > 0:
                f0 = rec.frames[k - 1]
                t0 = time.perf_counter()
                bad = [str(i) for i in (k - 1, k) if str(i) in seg_flags]
                if bad:
                    res = MatchResult(np.zeros((0, 10), np.float32), {}, f"segment flagged frame {', '.join(bad)}: {seg_flags[bad[-1]]}")
                else:
                    p0, p1 = matcher.propose(f0.color, f.color, f0.mask)
                    res = filter_and_lift(
                        cfg.match, p0, p1, frame_camera(rec.calibration, f0), frame_camera(rec.calibration, f),
                        f0.depth, f.depth, f0.mask, f.mask,
                    )
                seconds = time.perf_counter() - t0
            out.write(Frame(index=f.index, t_ns=f.t_ns, color=f.color, depth=f.depth, camera_pose=f.camera_pose,
                            mask=f.mask, matches=None if res is None else res.matches))
            if res is None:
                continue
            if res.flag:
                flags[str(f.index)] = res.flag
                log.warning("%s: pair (%d, %d) flagged: %s", seg_path, k - 1, k, res.flag)
            err = np.zeros(0)
            if locator is not None:
                err = match_errors(res.matches, truth.frames[k - 1].uv_gt, truth.frames[k].mesh_gt[0], locator)
            precision = float((err < PRECISION_RADIUS).mean()) if len(err) else np.nan
            rows.append(
                {
                    "frame": f.index,
                    "matches": len(res.matches),
                    "precision_1cm": precision,
                    "median_error_m": float(np.median(err)) if len(err) else np.nan,
                    "runtime_s": seconds,
                    **{f"n_{key}": v for key, v in res.counts.items()},
                    "flag": res.flag or "",
                }
            )
            if k in fig_pairs:
                text = f"{case} {k - 1}->{k}: {len(res.matches)} matches" + (
                    f", {100 * precision:.1f}% < 1 cm" if np.isfinite(precision) else ""
                )
                figs.append(match_figure(rec.frames[k - 1], f, f0.mask, f.mask, res, text))
        out.add_metadata("match", {"method": cfg.match.method, "flags": json.dumps(flags)})
    table = pd.DataFrame(rows)
    write_text(report_dir / "match" / f"{case}.csv", table.to_csv(index=False, float_format="%.6g"))
    if figs:
        write_png(report_dir / "match" / f"{case}.png", np.concatenate(figs, axis=0)[::2, ::2])
    if table.empty:
        return {"pairs": 0, "flagged": 0}
    n, prec = table["matches"].to_numpy(), table["precision_1cm"].to_numpy(float)
    has_truth = bool(np.isfinite(prec).any())
    return {
        "pairs": len(table),
        "flagged": len(flags),
        "median_matches": float(np.median(n)),
        "min_matches": int(n.min()),
        "precision_1cm": round(float(np.nansum(prec * n) / max(n[np.isfinite(prec)].sum(), 1)), 4) if has_truth else None,
        "min_pair_precision_1cm": round(float(np.nanmin(prec)), 4) if has_truth else None,
        "runtime_s_per_pair_median": round(float(table["runtime_s"].median()), 4),
    }


def run(
    cfg: Config,
    in_dir: Path = Path("data/segment"),
    demo_dir: Path | None = Path("data/demo"),
    out_dir: Path = Path("data/match"),
    report_dir: Path = Path("reports"),
    cases: tuple[str, ...] | None = None,
) -> dict:
    """Match the segmented recordings ``<in_dir>/<case>.mcap`` of ``cases`` (default ``cfg.demo.cases``).

    Ground truth, when ``<demo_dir>/<case>.mcap`` has it, gives each pair's precision: the
    share of matches within 1 cm (3-D) of the true correspondence.

    Returns:
        Per-case metrics and pooled figures, as in ``<report_dir>/metrics/match.json``.
    """
    in_dir, out_dir, report_dir = Path(in_dir), Path(out_dir), Path(report_dir)
    metrics: dict[str, dict] = {}
    for case in cases or cfg.demo.cases:
        demo = Path(demo_dir) / f"{case}.mcap" if demo_dir is not None else None
        metrics[case] = match_recording(cfg, in_dir / f"{case}.mcap", demo, out_dir / f"{case}.mcap", report_dir)
        log.info("match %s: %s", case, metrics[case])
    per = [m for m in metrics.values() if m.get("precision_1cm") is not None]
    if per:
        tables = [pd.read_csv(report_dir / "match" / f"{c}.csv") for c in metrics]
        allp = pd.concat(tables)
        metrics["_all"] = {
            "median_matches": float(allp["matches"].median()),
            "precision_1cm": round(float((allp["precision_1cm"] * allp["matches"]).sum() / allp["matches"].sum()), 4),
            "runtime_s_per_pair_median": round(float(allp["runtime_s"].median()), 4),
        }
    write_text(report_dir / "metrics" / "match.json", json.dumps(metrics, indent=2) + "\n")
    return metrics
