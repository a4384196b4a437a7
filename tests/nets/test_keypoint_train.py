"""Training loop: it learns, it is deterministic on the CPU, checkpoints round-trip."""

import numpy as np
import pytest
import torch

from tiebot.config import KeypointNetParams, KeypointTrainParams
from tiebot.nets.keypoint_train import load_checkpoint, net_config, save_checkpoint, train
from tiebot.nets.pointnet2 import KeypointNet
from tiebot.real2sim.keypoint_data import CloudSet

NET = KeypointNetParams(points=128, sa=((32, 0.1, 8, (16, 16)), (8, 0.3, 8, (32,)), (0, 0.0, 0, (32,))), fp=((32,), (32,), (16,)), head=16)


def _clouds(n=6, points=128, seed=0):
    """Straight strips along x with the keypoint field of their x coordinate."""
    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(-0.7, 0.7, (n * points, 1)), rng.uniform(-0.03, 0.03, (n * points, 1)), np.zeros((n * points, 1))]
    pts = pts.reshape(n, points, 3)
    centres = np.linspace(-0.65, 0.65, 5)
    prob = np.exp(-((pts[..., :1] - centres) ** 2) / (2 * 0.037**2))
    z = np.broadcast_to([0.0, 0.0, -1.0], pts.shape).copy()
    x = np.broadcast_to([1.0, 0.0, 0.0], pts.shape).copy()
    poses = np.tile(np.eye(4), (n, 5, 1, 1))
    poses[..., :3, 2] = [0.0, 0.0, -1.0]  # z down, x along +x: the strips' keypoint frames
    poses[..., :3, 1] = [0.0, -1.0, 0.0]
    return CloudSet(pts.astype(np.float32), np.full(pts.shape, 0.6, np.float32), prob.astype(np.float32), z, x, poses)


def _fit(steps, seed=0, net_params=NET):
    torch.manual_seed(seed)
    net = KeypointNet(net_config(net_params))
    hist = train(net, _clouds(), KeypointTrainParams(batch=4, lr=3e-3, rotate=0.1), steps, seed, torch.device("cpu"), "test")
    return net, hist


def test_training_lowers_the_loss_and_repeats_bit_for_bit():
    a, ha = _fit(25)
    b, hb = _fit(25)
    assert np.mean([h["total"] for h in ha[-5:]]) < 0.7 * np.mean([h["total"] for h in ha[:5]])
    for (ka, va), (kb, vb) in zip(a.state_dict().items(), b.state_dict().items()):
        assert ka == kb and torch.equal(va, vb), ka


def test_the_vote_head_learns_the_keypoint_frames():
    _, hist = _fit(25, net_params=NET.model_copy(update={"votes": True}))
    assert np.mean([h["vote"] for h in hist[-5:]]) < 0.7 * np.mean([h["vote"] for h in hist[:5]])


def test_checkpoint_round_trip_and_clear_errors(tmp_path):
    net, _ = _fit(2)
    path = tmp_path / "kp.pt"
    save_checkpoint(path, net, NET, {"steps": 2})
    back, params, meta = load_checkpoint(path)
    assert params == NET and meta == {"steps": 2} and not back.training
    xyz, rgb = torch.rand(1, 128, 3), torch.rand(1, 128, 3)
    with torch.no_grad():
        torch.testing.assert_close(back(xyz, rgb).prob, net.eval()(xyz, rgb).prob)
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        load_checkpoint(tmp_path / "missing.pt")
    torch.save({"state_dict": {}, "net": NET.model_dump(mode="json")}, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="bad.pt"):
        load_checkpoint(tmp_path / "bad.pt")
