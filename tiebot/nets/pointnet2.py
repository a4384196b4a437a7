"""PointNet++ (single-scale grouping) with the oriented-keypoint heads of TieBot.

Qi et al., "PointNet++: Deep Hierarchical Feature Learning on Point Sets" (NeurIPS 2017):
set abstraction (farthest-point sampling, ball query, a shared MLP, max-pooling) down,
feature propagation (inverse-distance interpolation of the 3 nearest, a shared MLP) back up.
TieBot (appendix A.3) puts three per-point heads on top:

* ``prob``: 5 channels, sigmoid (the paper drops the segmentation net's log-softmax), the
  closeness of each point to each keypoint;
* ``normal``: the z axis, the surface normal (unit vector);
* ``direction``: the x axis, the midline direction (unit vector).

No CPU wheels of torch-cluster / pyg exist here, so the layers are plain torch. Sampling and
grouping are vectorised over the batch (see ``benchmarks/pointnet2_ops.py``): on the CPU the
farthest-point sampling goes to ``fpsample`` (C++), on CUDA a batched torch loop.

Coordinates are metres; radii in :class:`NetConfig` are metres too, so clouds are centred but
never rescaled to a unit sphere.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

NUM_KEYPOINTS = 5


@dataclass(frozen=True)
class SALayer:
    """One set-abstraction level: ``npoint`` centres, ``nsample`` neighbours within ``radius`` (m).

    ``npoint = 0`` groups all points into one global feature, with their absolute (centred)
    coordinates: without such a level no feature knows *where* in the cloud it is.
    """

    npoint: int
    radius: float
    nsample: int
    mlp: tuple[int, ...]


@dataclass(frozen=True)
class NetConfig:
    """Architecture of :class:`KeypointNet`.

    Attributes:
        in_features: per-point input channels besides xyz (3 for RGB in [0, 1]). The first
            level also sees each point's centred xyz as features.
        sa: set-abstraction levels, coarse last.
        fp: MLP widths of the feature-propagation levels, coarse first (one per SA level).
        head: width of the shared head layer.
        votes: also a per-point, per-keypoint axes head (``vote_z``, ``vote_x``): each point
            predicts the z and x axes *of keypoint k* (not of itself), so points around a
            keypoint vote for one frame instead of averaging axes that turn under them.
        position_votes: also a per-point, per-keypoint offset head (``offset``): each point
            predicts where keypoint k is, relative to itself, so visible cloth can place a
            keypoint that a hand hides. It reads the shared head layer *detached*: trained
            through it, the votes turned the z axes (seed 0, one torch thread, z 21.4 -> 28.6 deg;
            docs/keypoints.md, "Position votes").
        offset_scale: the offset head's unit, m (a raw output of 1 is an offset this long).
    """

    in_features: int = 3
    sa: tuple[SALayer, ...] = field(
        default_factory=lambda: (
            SALayer(256, 0.05, 16, (32, 32, 64)),
            SALayer(64, 0.15, 16, (64, 64, 128)),
            SALayer(16, 0.40, 16, (128, 128, 256)),
            SALayer(0, 0.0, 0, (256, 256)),
        )
    )
    fp: tuple[tuple[int, ...], ...] = ((256, 256), (256, 128), (128, 128), (128, 64))
    head: int = 64
    votes: bool = False
    position_votes: bool = False
    offset_scale: float = 0.05

    def __post_init__(self) -> None:
        if len(self.fp) != len(self.sa):
            raise ValueError(f"need one feature-propagation level per set abstraction: {len(self.fp)} vs {len(self.sa)}")


# --- sampling and grouping ------------------------------------------------------------------


def farthest_point_sample(xyz: torch.Tensor, npoint: int) -> torch.Tensor:
    """Indices (B, npoint) of farthest-point samples of ``xyz`` (B, N, 3), starting at point 0.

    On the CPU each cloud goes to ``fpsample`` (about 20x faster than the torch loop, see the
    benchmark); on CUDA one loop over ``npoint`` runs for the whole batch.
    """
    B, N, _ = xyz.shape
    if npoint > N:
        raise ValueError(f"cannot sample {npoint} points from a cloud of {N}")
    if xyz.device.type == "cpu":
        import fpsample

        pts = xyz.detach().numpy().astype(np.float32, copy=False)
        idx = np.stack([fpsample.fps_sampling(pts[b], npoint, start_idx=0) for b in range(B)])
        return torch.from_numpy(idx.astype(np.int64))
    return farthest_point_sample_torch(xyz, npoint)


def farthest_point_sample_torch(xyz: torch.Tensor, npoint: int) -> torch.Tensor:
    """Batched farthest-point sampling in torch (any device): one step per sample, all clouds at once."""
    B, N, _ = xyz.shape
    idx = torch.zeros(B, npoint, dtype=torch.long, device=xyz.device)
    dist = torch.full((B, N), float("inf"), device=xyz.device, dtype=xyz.dtype)
    far = torch.zeros(B, dtype=torch.long, device=xyz.device)
    rows = torch.arange(B, device=xyz.device)
    for i in range(npoint):
        idx[:, i] = far
        d = ((xyz - xyz[rows, far][:, None, :]) ** 2).sum(-1)
        dist = torch.minimum(dist, d)
        far = dist.argmax(dim=1)
    return idx


def ball_query(radius: float, nsample: int, xyz: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
    """Indices (B, S, nsample) of the ``nsample`` nearest points within ``radius`` of each centre.

    Centres with fewer neighbours in the ball repeat their nearest point (which is the centre
    itself when centres are samples of ``xyz``), as the reference CUDA op repeats its first hit.
    Vectorised: one distance matrix and one ``topk`` per batch.
    """
    d = torch.cdist(centres, xyz)  # (B, S, N)
    k = min(nsample, xyz.shape[1])
    dist, idx = torch.topk(d, k, dim=-1, largest=False, sorted=True)
    idx = torch.where(dist <= radius, idx, idx[..., :1])
    if k < nsample:
        idx = torch.cat([idx, idx[..., :1].expand(-1, -1, nsample - k)], dim=-1)
    return idx


def gather(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``points`` (B, N, C) at ``idx`` (B, ...) → (B, ..., C)."""
    B = points.shape[0]
    flat = idx.reshape(B, -1)
    out = torch.gather(points, 1, flat[..., None].expand(-1, -1, points.shape[-1]))
    return out.reshape(*idx.shape, points.shape[-1])


# --- layers ---------------------------------------------------------------------------------


def _mlp(channels: list[int], conv: type[nn.Module]) -> nn.Sequential:
    layers: list[nn.Module] = []
    bn = nn.BatchNorm2d if conv is nn.Conv2d else nn.BatchNorm1d
    for c_in, c_out in zip(channels[:-1], channels[1:]):
        layers += [conv(c_in, c_out, 1, bias=False), bn(c_out), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class SetAbstraction(nn.Module):
    """Sample centres, group neighbours in a ball, shared MLP on (relative xyz, features), max-pool."""

    def __init__(self, layer: SALayer, in_channels: int):
        super().__init__()
        self.layer = layer
        self.mlp = _mlp([in_channels + 3, *layer.mlp], nn.Conv2d)

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """xyz (B, N, 3), feats (B, N, C) or None → centres (B, S, 3), features (B, S, C')."""
        L = self.layer
        if L.npoint == 0:
            grouped = xyz if feats is None else torch.cat([xyz, feats], dim=-1)
            x = self.mlp(grouped.transpose(1, 2)[:, :, None, :])  # (B, C', 1, N)
            return xyz.new_zeros(xyz.shape[0], 1, 3), x.max(dim=-1).values.transpose(1, 2)
        centres = gather(xyz, farthest_point_sample(xyz, L.npoint))
        idx = ball_query(L.radius, L.nsample, xyz, centres)
        grouped = gather(xyz, idx) - centres[:, :, None, :]  # (B, S, K, 3)
        if feats is not None:
            grouped = torch.cat([grouped, gather(feats, idx)], dim=-1)
        x = self.mlp(grouped.permute(0, 3, 1, 2))  # (B, C', S, K)
        return centres, x.max(dim=-1).values.transpose(1, 2)


class FeaturePropagation(nn.Module):
    """Interpolate coarse features at the fine points (3 nearest, inverse distance), concat, MLP."""

    def __init__(self, in_channels: int, mlp: tuple[int, ...]):
        super().__init__()
        self.mlp = _mlp([in_channels, *mlp], nn.Conv1d)

    def forward(self, fine_xyz, coarse_xyz, fine_feats, coarse_feats) -> torch.Tensor:
        d = torch.cdist(fine_xyz, coarse_xyz)
        k = min(3, coarse_xyz.shape[1])
        dist, idx = torch.topk(d, k, dim=-1, largest=False)
        w = 1.0 / (dist + 1e-8)
        w = w / w.sum(dim=-1, keepdim=True)
        x = (gather(coarse_feats, idx) * w[..., None]).sum(dim=2)
        if fine_feats is not None:
            x = torch.cat([fine_feats, x], dim=-1)
        return self.mlp(x.transpose(1, 2)).transpose(1, 2)


@dataclass
class KeypointOutput:
    """Per-point predictions: ``prob`` (B, N, 5) in [0, 1]; ``normal``, ``direction`` (B, N, 3) unit."""

    prob: torch.Tensor
    normal: torch.Tensor
    direction: torch.Tensor
    vote_z: torch.Tensor | None = None  # (B, N, 5, 3) unit: keypoint k's z axis as point n sees it
    vote_x: torch.Tensor | None = None
    offset: torch.Tensor | None = None  # (B, N, 5, 3) m: keypoint k's position minus point n's


class KeypointNet(nn.Module):
    """PointNet++ segmentation backbone with TieBot's keypoint, normal and midline heads.

    Input: ``xyz`` (B, N, 3) metres, centred; ``feats`` (B, N, in_features) or None.
    """

    def __init__(self, cfg: NetConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or NetConfig()
        self.sa = nn.ModuleList()
        widths = [cfg.in_features + 3]  # the first level's features: xyz and the inputs
        c = cfg.in_features + 3
        for layer in cfg.sa:
            self.sa.append(SetAbstraction(layer, c))
            c = layer.mlp[-1]
            widths.append(c)
        self.fp = nn.ModuleList()
        for i, mlp in enumerate(cfg.fp):
            skip = widths[len(cfg.sa) - 1 - i]  # features of the finer level
            self.fp.append(FeaturePropagation(c + skip, mlp))
            c = mlp[-1]
        self.shared = _mlp([c, cfg.head], nn.Conv1d)
        self.prob = nn.Conv1d(cfg.head, NUM_KEYPOINTS, 1)
        self.normal = nn.Conv1d(cfg.head, 3, 1)
        self.direction = nn.Conv1d(cfg.head, 3, 1)
        self.votes = nn.Conv1d(cfg.head, NUM_KEYPOINTS * 6, 1) if cfg.votes else None
        self.offset = nn.Conv1d(cfg.head, NUM_KEYPOINTS * 3, 1) if cfg.position_votes else None

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor | None = None) -> KeypointOutput:
        if (feats is None) != (self.cfg.in_features == 0) or (feats is not None and feats.shape[-1] != self.cfg.in_features):
            raise ValueError(f"the network expects {self.cfg.in_features} input features per point, got {None if feats is None else feats.shape[-1]}")
        first = xyz if feats is None else torch.cat([xyz, feats], dim=-1)
        levels = [(xyz, first)]
        for sa in self.sa:
            levels.append(sa(*levels[-1]))
        x = levels[-1][1]
        for i, fp in enumerate(self.fp):
            fine_xyz, fine_feats = levels[-2 - i]
            x = fp(fine_xyz, levels[-1 - i][0], fine_feats, x)
        h = self.shared(x.transpose(1, 2))
        vz = vx = None
        if self.votes is not None:
            v = self.votes(h).transpose(1, 2).reshape(h.shape[0], h.shape[2], NUM_KEYPOINTS, 2, 3)
            v = F.normalize(v, dim=-1)
            vz, vx = v[..., 0, :], v[..., 1, :]
        offset = None
        if self.offset is not None:
            offset = self.cfg.offset_scale * self.offset(h.detach()).transpose(1, 2).reshape(h.shape[0], h.shape[2], NUM_KEYPOINTS, 3)
        return KeypointOutput(
            prob=torch.sigmoid(self.prob(h)).transpose(1, 2),
            normal=F.normalize(self.normal(h), dim=1).transpose(1, 2),
            direction=F.normalize(self.direction(h), dim=1).transpose(1, 2),
            vote_z=vz, vote_x=vx, offset=offset,
        )
