"""The segmenters: first-frame detection, hands excluded, occlusion flags, the plug-in seam."""

import numpy as np
import pytest

from tiebot.config import Config, PromptConfig
from tiebot.eval.perception import mask_iou
from tiebot.io.recording import read_recording
from tiebot.perception.segment import ClassicalSegmenter, SegmentationError, far_side_of_jumps, make_segmenter

from .conftest import render_tie_frames


def test_finds_the_tie_then_flags_the_hidden_frame_and_recovers(occluded_recording):
    rec = read_recording(occluded_recording)
    cfg = Config()
    seg = make_segmenter(cfg.segment, rec.calibration, 0, str(rec.path))
    results = [seg.segment(f) for f in rec.frames]
    assert mask_iou(results[0].mask, rec.frames[0].mask_gt) > 0.97
    assert results[1].flag is not None and "occluded" in results[1].flag and not results[1].mask.any()
    assert results[2].flag is None and mask_iou(results[2].mask, rec.frames[2].mask_gt) > 0.97
    # Frame 3: a hand rests on the tie; its pixels are not tie.
    f3 = rec.frames[3]
    assert mask_iou(results[3].mask, f3.mask_gt) > 0.95
    hand = ~f3.mask_gt & np.isfinite(f3.depth) & (f3.depth < np.nanmedian(f3.depth) - 0.02)
    assert hand.sum() > 500 and (results[3].mask & hand).sum() < 0.02 * hand.sum()


def test_an_empty_first_frame_stops_with_how_to_give_a_prompt():
    calib, frames = render_tie_frames([5.0])
    seg = ClassicalSegmenter(Config().segment, calib, 0, "empty.mcap")
    with pytest.raises(SegmentationError, match=r"empty.mcap: frame 0: no tie found.*segment\.prompt\.box"):
        seg.segment(frames[0])


def test_a_prompt_box_restricts_the_first_frame():
    calib, frames = render_tie_frames([0.0])
    cfg = Config().segment
    box = cfg.model_copy(update={"prompt": PromptConfig(box=(0, 0, 5, 5))})
    with pytest.raises(SegmentationError, match="no tie found"):
        ClassicalSegmenter(box, calib).segment(frames[0])
    truth = frames[0].mask_gt
    r, c = np.argwhere(truth)[len(np.argwhere(truth)) // 2]
    pts = cfg.model_copy(update={"prompt": PromptConfig(points=((float(c), float(r)),))})
    assert mask_iou(ClassicalSegmenter(pts, calib).segment(frames[0]).mask, truth) > 0.97


def test_sam_plugin_without_weights_fails_clearly(tmp_path, calib):
    cfg = Config().segment
    with pytest.raises(SegmentationError, match="segment.weights is not set"):
        make_segmenter(cfg.model_copy(update={"method": "sam"}), calib)
    missing = tmp_path / "sam_vit_b.pth"
    with pytest.raises(SegmentationError, match=f"SAM checkpoint {missing} not found"):
        make_segmenter(cfg.model_copy(update={"method": "sam", "weights": str(missing)}), calib)


def test_far_side_of_a_depth_jump_is_cut():
    d = np.full((4, 6), 1.0, np.float32)
    d[:, 3:] = 0.98  # a 2 cm step: columns 3+ are nearer
    cut = far_side_of_jumps(d, 0.005)
    assert cut[:, 2].all() and not cut[:, 3].any() and cut.sum() == 4
