"""PointNet++ layers and the keypoint network: shapes, sampling and grouping against brute force."""

import pytest
import torch

from tiebot.config import KeypointNetParams
from tiebot.nets.keypoint_train import net_config
from tiebot.nets.pointnet2 import (
    KeypointNet,
    NetConfig,
    SALayer,
    ball_query,
    farthest_point_sample,
    farthest_point_sample_torch,
)


def test_network_shapes_on_a_small_cloud():
    torch.manual_seed(0)
    cfg = NetConfig(in_features=3, sa=(SALayer(32, 0.1, 8, (16, 16)), SALayer(8, 0.3, 8, (32,)), SALayer(0, 0.0, 0, (32,))),
                    fp=((32,), (32,), (16,)), head=16)
    net = KeypointNet(cfg).eval()
    xyz, rgb = torch.rand(2, 100, 3) * 0.5, torch.rand(2, 100, 3)
    with torch.no_grad():
        out = net(xyz, rgb)
    assert out.prob.shape == (2, 100, 5) and out.normal.shape == (2, 100, 3) and out.direction.shape == (2, 100, 3)
    assert float(out.prob.min()) >= 0.0 and float(out.prob.max()) <= 1.0
    torch.testing.assert_close(out.normal.norm(dim=-1), torch.ones(2, 100))
    torch.testing.assert_close(out.direction.norm(dim=-1), torch.ones(2, 100))
    with pytest.raises(ValueError, match="input features"):
        net(xyz, None)
    assert out.vote_z is None and out.vote_x is None  # no vote head unless asked for


def test_vote_head_gives_unit_axes_per_point_and_keypoint():
    torch.manual_seed(0)
    cfg = NetConfig(in_features=3, sa=(SALayer(32, 0.1, 8, (16, 16)), SALayer(0, 0.0, 0, (32,))), fp=((32,), (16,)), head=16, votes=True)
    with torch.no_grad():
        out = KeypointNet(cfg).eval()(torch.rand(2, 100, 3) * 0.5, torch.rand(2, 100, 3))
    assert out.vote_z.shape == (2, 100, 5, 3) and out.vote_x.shape == (2, 100, 5, 3)
    torch.testing.assert_close(out.vote_z.norm(dim=-1), torch.ones(2, 100, 5))
    torch.testing.assert_close(out.vote_x.norm(dim=-1), torch.ones(2, 100, 5))


def test_default_network_from_params_runs_forward_and_backward():
    net = KeypointNet(net_config(KeypointNetParams()))
    out = net(torch.rand(2, 1024, 3), torch.rand(2, 1024, 3))
    (out.prob.mean() + out.normal.sum() * 0 + out.direction.mean()).backward()
    assert all(p.grad is not None for p in net.parameters() if p.requires_grad)


def test_fps_matches_the_torch_loop_and_spreads_points():
    g = torch.Generator().manual_seed(1)
    xyz = torch.rand(3, 500, 3, generator=g)
    a = farthest_point_sample(xyz, 64)
    b = farthest_point_sample_torch(xyz, 64)
    assert torch.equal(a, b)
    for k in range(3):
        assert len(torch.unique(a[k])) == 64 and a[k, 0] == 0
        # Each new sample is the farthest point from the ones before it.
        chosen = xyz[k, a[k]]
        d_prev = torch.cdist(xyz[k], chosen[:10]).min(dim=1).values
        assert torch.isclose(d_prev.max(), torch.cdist(chosen[10:11], chosen[:10]).min())


def test_ball_query_against_brute_force():
    g = torch.Generator().manual_seed(2)
    xyz = torch.rand(2, 300, 3, generator=g)
    centres = xyz[:, :20]
    r, k = 0.15, 16
    idx = ball_query(r, k, xyz, centres)
    assert idx.shape == (2, 20, k)
    for b in range(2):
        d = torch.cdist(centres[b], xyz[b])
        for s in range(20):
            inside = set(torch.nonzero(d[s] <= r).flatten().tolist())
            got = set(idx[b, s].tolist())
            assert got <= inside  # never a point outside the ball
            assert len(got) == min(k, len(inside))  # the k nearest inside, padding repeats
            assert idx[b, s, 0] == s  # the nearest point of a sampled centre is itself


def test_offset_head_votes_per_point_and_keypoint_without_training_the_trunk():
    torch.manual_seed(0)
    cfg = NetConfig(in_features=3, sa=(SALayer(32, 0.1, 8, (16, 16)), SALayer(0, 0.0, 0, (32,))), fp=((32,), (16,)), head=16,
                    position_votes=True, offset_scale=0.05)
    net = KeypointNet(cfg)
    out = net(torch.rand(2, 100, 3) * 0.5, torch.rand(2, 100, 3))
    assert out.offset.shape == (2, 100, 5, 3)
    out.offset.square().sum().backward()
    # The head reads detached features: its loss moves the head and nothing upstream of it.
    for name, p in net.named_parameters():
        assert (p.grad is not None and p.grad.abs().sum() > 0) == name.startswith("offset."), name
