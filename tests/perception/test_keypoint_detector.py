"""The detector's input: a cloud, and the hand's points where the net was trained with them."""

import numpy as np
import pytest
import torch

from tiebot.config import KeypointDecodeParams, KeypointNetParams
from tiebot.nets.keypoint_train import net_config
from tiebot.nets.pointnet2 import KeypointNet
from tiebot.perception.keypoints import KeypointDetector, KeypointError, sample_cloth_and_hand

SMALL = dict(points=128, sa=((32, 0.1, 8, (16, 16)), (0, 0.0, 0, (32,))), fp=((32,), (16,)), head=16)


def _detector(hand: bool, hand_points: int = 0) -> KeypointDetector:
    torch.manual_seed(0)
    params = KeypointNetParams(hand=hand, hand_points=hand_points, **SMALL)
    return KeypointDetector(KeypointNet(net_config(params)), params, KeypointDecodeParams(position="top", axes="top"))


def test_a_hand_detector_takes_the_hand_and_flags_its_points():
    rng = np.random.default_rng(0)
    cloth, col = rng.uniform(0, 0.5, (300, 3)) * [1, 1, 0.01], rng.uniform(0, 1, (300, 3))
    hand = (rng.uniform(0, 0.1, (60, 3)) + [0.2, 0.2, 0.05], rng.uniform(0, 1, (60, 3)))
    det = _detector(hand=True)
    assert det.net.cfg.in_features == 4  # RGB and the hand flag
    with pytest.raises(KeypointError, match="hand"):
        det.predict(cloth, col)
    kp, out = det.predict(cloth, col, hand=hand)
    assert kp.poses.shape == (5, 4, 4) and len(out["points"]) == 128
    # the flagged points are the hand's: 5 cm up, the cloth lies flat at z < 0.5 cm
    assert 0 < (~out["cloth"]).sum() < 128 and (out["points"][~out["cloth"], 2] >= 0.05).all()
    assert (out["points"][out["cloth"], 2] < 0.01).all()
    kp_empty, out_empty = det.predict(cloth, col, hand=(np.zeros((0, 3)), np.zeros((0, 3))))
    assert out_empty["cloth"].all()  # no hand seen: the cloth alone, flag 0


def test_a_plain_detector_ignores_the_hand():
    rng = np.random.default_rng(1)
    cloth, col = rng.uniform(0, 0.5, (300, 3)), rng.uniform(0, 1, (300, 3))
    det = _detector(hand=False)
    a, _ = det.predict(cloth, col)
    b, out = det.predict(cloth, col, hand=(rng.uniform(0, 1, (50, 3)), rng.uniform(0, 1, (50, 3))))
    np.testing.assert_array_equal(a.poses, b.poses)
    assert out["cloth"].all()


def test_hand_points_are_sampled_on_top_of_the_cloth():
    """``hand_points``: the cloth keeps its ``points`` samples, the hand gets its own budget."""
    rng = np.random.default_rng(2)
    cloth, col = rng.uniform(0, 0.5, (300, 3)) * [1, 1, 0.01], rng.uniform(0, 1, (300, 3))
    hand = (rng.uniform(0, 0.1, (400, 3)) + [0.2, 0.2, 0.05], rng.uniform(0, 1, (400, 3)))
    det = _detector(hand=True, hand_points=32)
    kp, out = det.predict(cloth, col, hand=hand)
    assert len(out["points"]) == 160 and out["cloth"].sum() == 128  # 128 of cloth, 32 of the hand
    assert len(np.unique(out["points"][out["cloth"]], axis=0)) == 128  # FPS over the cloth alone: no repeats
    # as one pool (hand_points 0) the larger hand takes most of the 128 samples
    _, pooled = _detector(hand=True).predict(cloth, col, hand=hand)
    assert pooled["cloth"].sum() < 100
    _, none = det.predict(cloth, col, hand=(np.zeros((0, 3)), np.zeros((0, 3))))
    assert len(none["points"]) == 160 and none["cloth"].all()  # no hand: cloth samples fill its places


def test_sample_cloth_and_hand_repeats_a_small_hand():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(200, 3))
    hand = np.zeros(200, bool)
    hand[:5] = True
    idx = sample_cloth_and_hand(pts, hand, 64, 16, rng)
    assert len(idx) == 80 and not hand[idx[:64]].any() and hand[idx[64:]].all()


def test_hand_points_need_the_hand():
    with pytest.raises(ValueError, match="hand_points"):
        KeypointNetParams(hand_points=32, **SMALL)


def test_the_detector_puts_its_net_on_its_own_device():
    # A checkpoint loads on the CPU while the detector may run elsewhere (keypoint_table on CUDA
    # once fed CPU weights CUDA tensors); "meta" stands in for a GPU on a CPU-only machine.
    params = KeypointNetParams(**SMALL)
    det = KeypointDetector(KeypointNet(net_config(params)), params, KeypointDecodeParams(), device="meta")
    assert {p.device.type for p in det.net.parameters()} == {"meta"} and not det.net.training
