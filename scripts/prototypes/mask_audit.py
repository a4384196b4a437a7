"""PROTOTYPE (a diagnostic, not used by the pipeline): where does perception hand HFM bad data?

Compares the `segment` stage's masks with the demo's true visible cloth (`/tie/mask_gt`) frame by
frame and lists, per case, the frames whose mask takes pixels off the cloth (false positives:
a palm taken for tie put the ring_lift fit 3.6 cm too high, session 39) or misses cloth standing
above the hand term's `min_height`. It then lists "phantom hands": frame pairs whose previous
frame has no demonstrator's hand (the demo's `hands` metadata) while `hand_motion` sees one
(missed cloth taken for a hand, as at the knot's frames 71-78).

    python scripts/prototypes/mask_audit.py knot ring_lift --min-pixels 50
    python scripts/prototypes/mask_audit.py knot --fresh        # segment anew with the current code
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main() -> None:
    from tiebot.config import load
    from tiebot.io.recording import read_recording
    from tiebot.perception.hand import hand_motion
    from tiebot.perception.segment import make_segmenter, world_points

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="+")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--min-pixels", type=int, default=50, help="list a frame when its mask errs on more pixels")
    ap.add_argument("--fresh", action="store_true", help="segment the demo anew instead of reading data/segment")
    args = ap.parse_args()
    cfg = load(args.params)
    hand_cfg = cfg.mesh_sequence.hfm.hand
    for case in args.cases:
        truth = read_recording(f"data/demo/{case}.mcap")
        stored = read_recording(f"data/segment/{case}.mcap")
        seg = make_segmenter(cfg.segment, truth.calibration, cfg.seed, case) if args.fresh else None
        hands = json.loads(truth.metadata.get("tiebot", {}).get("hands", "[]"))
        wrong, ious = [], []
        for f, fr in enumerate(truth.frames):
            mask = seg.segment(fr).mask if seg is not None else stored.frames[f].mask
            gt = fr.mask_gt
            with np.errstate(invalid="ignore"):
                high = world_points(truth.calibration, fr)[..., 2] > hand_cfg.min_height
            fp, fn_high = int((mask & ~gt).sum()), int((gt & ~mask & high).sum())
            ious.append((mask & gt).sum() / max((mask | gt).sum(), 1))
            if fp > args.min_pixels or fn_high > args.min_pixels:
                wrong.append((f, fp, fn_high))
        print(f"{case}: worst IoU {min(ious):.3f} (frame {int(np.argmin(ious))}); frames (frame, px off the cloth, "
              f"cloth px missed above {hand_cfg.min_height} m): {wrong}")
        phantom = []
        for t in range(1, len(stored.frames)):
            if hands and not hands[t - 1]:
                hm = hand_motion(stored.calibration, stored.frames[t - 1], stored.frames[t], hand_cfg)
                if hm.seen:
                    phantom.append((t, len(hm.start)))
        print(f"{case}: phantom hands (t, hand points at t-1 where the demo has no hand): {phantom}")


if __name__ == "__main__":
    main()
