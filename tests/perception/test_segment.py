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


def test_a_region_continuing_an_arm_is_its_hand_and_cloth_beside_it_is_not(calib):
    labels = np.zeros((20, 20), np.int32)
    h = np.zeros((20, 20))
    labels[0:10, 5:10], h[0:10, 5:10] = 1, 0.07  # the arm's end, 7 cm up
    labels[10:15, 5:10], h[10:15, 5:10] = 2, 0.06  # the palm just below it, 1 cm lower
    labels[0:10, 11:16], h[0:10, 11:16] = 3, 0.005  # cloth beside the arm, 6.5 cm lower
    labels[16:20, 0:20], h[16:20, 0:20] = 4, 0.005  # cloth out of reach of the arm
    arm = np.array([False, True, False, False, False])
    seg = ClassicalSegmenter(Config().segment, calib)
    assert seg._hands(labels, 5, arm, h).tolist() == [False, False, True, False, False]
    assert not seg._hands(labels, 5, np.zeros(5, bool), h).any()


def test_a_palm_cut_from_its_arm_is_arm_and_never_comes_back(calib):
    # A region the flow lost near the tie comes back when it is tie-coloured or unlike every
    # arm seen (the tie's other side); a palm, unlike the arm's sleeve, would come back too,
    # unless it is taken for part of its arm (found by _hands), as segment() does.
    from tiebot.io.recording import Frame
    from tiebot.perception.colour import ColourModel, to_lab

    rng = np.random.default_rng(0)
    red, blue_grey, skin = (178, 34, 40), (64, 77, 115), (219, 171, 140)
    seg = ClassicalSegmenter(Config().segment, calib)

    def model(rgb):
        px = np.clip(np.array(rgb) + rng.normal(0, 4, (400, 3)), 0, 255).astype(np.uint8)
        return ColourModel(2, 0).fit(to_lab(px))

    seg.tie, seg.distractor = model(red), model(blue_grey)
    seg.prior = np.zeros((40, 40), bool)
    seg.prior[5:10, 5:35] = True
    labels = np.zeros((40, 40), np.int32)
    labels[12:20, 5:15], labels[12:20, 20:30] = 1, 2  # a palm, and a piece of tie
    color = np.full((40, 40, 3), 200, np.uint8)
    color[labels == 1], color[labels == 2] = skin, red
    frame = Frame(index=1, t_ns=0, color=color, depth=np.ones((40, 40), np.float32))
    area = np.bincount(labels.ravel(), minlength=3)
    kept = np.zeros(3, bool)
    assert seg._recovered(frame, labels, 3, area, kept).tolist() == [False, True, True]
    arm = np.array([False, True, False])  # the palm, continuing an arm
    assert seg._recovered(frame, labels, 3, area, kept | arm).tolist() == [False, False, True]
