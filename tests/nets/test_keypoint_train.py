"""Training loop: it learns, it is deterministic on the CPU, checkpoints round-trip."""

import numpy as np
import pytest
import torch

from tiebot.config import KeypointNetParams, KeypointTrainParams
from tiebot.nets.keypoint_train import load_checkpoint, make_batch, net_config, probability_loss, save_checkpoint, train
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
    poses[..., :3, 3] = np.c_[centres, np.zeros((5, 2))]
    return CloudSet(pts.astype(np.float32), np.full(pts.shape, 0.6, np.float32), prob.astype(np.float32), z, x, poses)


def _fit(steps, seed=0, net_params=NET):
    torch.manual_seed(seed)
    net = KeypointNet(net_config(net_params))
    hist = train(net, _clouds(), KeypointTrainParams(batch=4, lr=3e-3, rotate=0.1), steps, seed, torch.device("cpu"), "test")
    return net, hist


def test_training_lowers_the_loss_and_repeats_bit_for_bit():
    # 40 steps: the positive-weighted L2 falls more slowly on these strips (25 steps: 1.94 ->
    # 1.42, 40 steps: -> 1.16); 25 were enough for the plain loss.
    a, ha = _fit(40)
    b, hb = _fit(40)
    assert np.mean([h["total"] for h in ha[-5:]]) < 0.7 * np.mean([h["total"] for h in ha[:5]])
    for (ka, va), (kb, vb) in zip(a.state_dict().items(), b.state_dict().items()):
        assert ka == kb and torch.equal(va, vb), ka


def test_the_vote_head_learns_the_keypoint_frames():
    _, hist = _fit(25, net_params=NET.model_copy(update={"votes": True}))
    assert np.mean([h["vote"] for h in hist[-5:]]) < 0.7 * np.mean([h["vote"] for h in hist[:5]])


def test_position_votes_learn_offsets_and_leave_the_rest_of_the_net_as_it_trains_without_them():
    # 150 steps: a linear head on detached features learns slowly (25 steps: 2.22 -> 2.00,
    # 150: 2.28 -> 1.32).
    plain, _ = _fit(150)
    voting, hist = _fit(150, net_params=NET.model_copy(update={"position_votes": True}))
    assert np.mean([h["offset"] for h in hist[-5:]]) < 0.7 * np.mean([h["offset"] for h in hist[:5]])
    mine = voting.state_dict()
    for k, v in plain.state_dict().items():  # the head is detached: the trunk trains bit for bit as without it
        assert torch.equal(v, mine[k]), k
    assert {k for k in mine if k not in plain.state_dict()} == {"offset.weight", "offset.bias"}


def test_batch_keypoints_follow_the_augmentation_of_the_points():
    cs = _clouds(n=3)
    k = np.argmin(np.abs(cs.points[..., 0:1] - cs.poses[:, None, :, 0, 3]), axis=1)  # (3, 5): the point nearest each keypoint
    cs.points[np.arange(3)[:, None], k] = cs.poses[:, :, :3, 3]  # ... moved onto it
    b = make_batch(cs, np.arange(3), KeypointTrainParams(noise=0.0, rotate=1.0, tilt=0.3, scale=(0.5, 1.5)),
                   np.random.default_rng(3), False, torch.device("cpu"))
    on = b.xyz[torch.arange(3)[:, None], torch.as_tensor(k)]
    torch.testing.assert_close(b.kpos, on, atol=1e-6, rtol=0)
    assert b.kpos.abs().max() > 0.3  # rotated and scaled, not all at the origin


def test_the_positive_weight_restores_the_gradient_on_a_missed_keypoint():
    # One point on a keypoint (label 1) whose sigmoid saturated at p = 0.02, one off it.
    logits = torch.tensor([[[-3.9], [-3.9]]], requires_grad=True)
    label = torch.tensor([[[1.0], [0.0]]])
    grads = []
    for w in (0.0, 10.0):
        logits.grad = None
        loss = probability_loss(torch.sigmoid(logits), label, w)
        p = torch.sigmoid(logits.detach())
        torch.testing.assert_close(loss, ((1 + w * label) * (p - label) ** 2).sum(-1).mean())
        loss.backward()
        grads.append(logits.grad.clone())
    # 11x on the keypoint's point, unchanged off it: the plain gradient there is only ~0.02.
    torch.testing.assert_close(grads[1][0, 0], 11 * grads[0][0, 0])
    torch.testing.assert_close(grads[1][0, 1], grads[0][0, 1])
    assert abs(grads[0][0, 0].item()) < 0.02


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
