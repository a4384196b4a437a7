"""Training the keypoint detector: losses, augmentation, schedule, checkpoints.

As in TieBot's appendix table: L2 on the keypoint probabilities, L1 on the normal and midline
directions, Adam, a cosine learning-rate schedule after a linear warm-up, augmentation with
Gaussian point noise, random scale and rotation. Clouds are centred on their horizontal
centroid (heights above the table are kept) and keep metric scale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from tiebot.config import KeypointNetParams, KeypointTrainParams
from tiebot.io.atomic import atomic_path
from tiebot.nets.pointnet2 import KeypointNet, NetConfig, SALayer


def net_config(params: KeypointNetParams) -> NetConfig:
    return NetConfig(
        in_features=(3 if params.colour else 0) + (1 if params.hand else 0),
        sa=tuple(SALayer(n, r, k, tuple(m)) for n, r, k, m in params.sa),
        fp=tuple(tuple(m) for m in params.fp),
        head=params.head,
        votes=params.votes,
        position_votes=params.position_votes,
        offset_scale=params.offset_scale,
    )


def resolve_device(device: str) -> torch.device:
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("keypoints.device is 'cuda' but torch sees no CUDA device (use cpu or auto)")
    return torch.device(device)


def centre(points: np.ndarray) -> np.ndarray:
    """(…, 3) offset that centres clouds (…, N, 3) horizontally; heights are kept."""
    c = points.mean(axis=-2)
    c[..., 2] = 0.0
    return c


def _rotations(rng: np.random.Generator, n: int, rotate: float, tilt: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    yaw = rng.uniform(-rotate, rotate, n)
    tilt_axis = rng.uniform(0, 2 * np.pi, n)
    tilt_angle = rng.uniform(0, tilt, n)
    r_tilt = Rotation.from_rotvec(np.c_[np.cos(tilt_axis), np.sin(tilt_axis), np.zeros(n)] * tilt_angle[:, None])
    return (r_tilt * Rotation.from_rotvec(np.c_[np.zeros((n, 2)), yaw])).as_matrix()


@dataclass
class Batch:
    xyz: torch.Tensor
    feats: torch.Tensor | None
    prob: torch.Tensor
    z: torch.Tensor
    x: torch.Tensor
    kz: torch.Tensor  # (B, 5, 3) each keypoint's z axis
    kx: torch.Tensor
    kpos: torch.Tensor  # (B, 5, 3) m: each keypoint's position, augmented and centred as xyz


def make_batch(clouds, idx: np.ndarray, params: KeypointTrainParams | None, rng: np.random.Generator,
               colour: bool, device: torch.device) -> Batch:
    """A batch of clouds ``idx`` of a :class:`~tiebot.real2sim.keypoint_data.CloudSet`, augmented when ``params``."""
    pts = clouds.points[idx].astype(np.float64)
    c = centre(pts)[:, None, :]
    pts = pts - c
    z, x, col = clouds.z[idx].astype(np.float64), clouds.x[idx].astype(np.float64), clouds.colours[idx]
    kz, kx = clouds.poses[idx, :, :3, 2].astype(np.float64), clouds.poses[idx, :, :3, 0].astype(np.float64)
    kpos = clouds.poses[idx, :, :3, 3].astype(np.float64) - c
    if params is not None:
        R = _rotations(rng, len(idx), params.rotate, params.tilt)
        s = rng.uniform(*params.scale, (len(idx), 1, 1))
        pts = np.einsum("bij,bnj->bni", R, pts) * s
        kpos = np.einsum("bij,bnj->bni", R, kpos) * s  # the point noise is per point: keypoints skip it
        pts += rng.normal(0.0, params.noise, pts.shape)
        z, x = np.einsum("bij,bnj->bni", R, z), np.einsum("bij,bnj->bni", R, x)
        kz, kx = np.einsum("bij,bnj->bni", R, kz), np.einsum("bij,bnj->bni", R, kx)
        col = np.clip(col * rng.uniform(1 - params.colour_jitter, 1 + params.colour_jitter, (len(idx), 1, 1)), 0, 1)
        if params.shift:
            # Drawn last, and only when on, so that shift 0 trains bit for bit as before.
            move = np.zeros((len(idx), 1, 3))
            move[..., :2] = rng.normal(0.0, params.shift, (len(idx), 1, 2))
            pts, kpos = pts + move, kpos + move
    t = lambda a: torch.as_tensor(np.asarray(a, np.float32), device=device)  # noqa: E731
    feats = [col] if colour else []
    if clouds.hand is not None:
        feats.append(clouds.hand[idx][..., None])  # 1 on the hand's points (keypoints.net.hand)
    feats = t(np.concatenate(feats, axis=-1)) if feats else None
    return Batch(t(pts), feats, t(clouds.prob[idx]), t(z), t(x), t(kz), t(kx), t(kpos))


def probability_loss(pred: torch.Tensor, label: torch.Tensor, positive_weight: float = 0.0) -> torch.Tensor:
    """L2 between probabilities (B, N, 5), summed over the channels and averaged over points,
    each point weighted by ``1 + positive_weight * label``.

    Why the weight: a keypoint's labels are near 1 on a few points only (the narrow tip's
    sigma-ball holds ~2 % of a cloud), and where the sigmoid has saturated near 0 on them the
    plain L2 gradient, 2 (p - y) p (1 - p), all but vanishes. Measured (Table 3 frame 78, the
    same clouds and warm start): the plain loss left the narrow tip at p <= 0.02 on every
    front-up view, *training* clouds included (0.266 m off); weight 10 found it (0.006 m).
    """
    err = (pred - label) ** 2
    if positive_weight:
        err = err * (1.0 + positive_weight * label)
    return err.sum(-1).mean()


def offset_loss(offset: torch.Tensor, b: Batch, vote_width: float, scale: float) -> torch.Tensor:
    """Smooth L1 (in units of ``scale`` m, beta 0.2) between each point's predicted offset
    (B, N, 5, 3) to each keypoint and the true one, weighted by the wide label
    ``q = p ** (1 / vote_width**2)``, i.e. exp(-d² / 2 (vote_width σ)²) on the same geodesic d.

    Why the wide label: the votes are for keypoints the cloud may lack (a hand over the tip), so
    points well along the tie must learn them too; far points (q -> 0) don't, since an offset
    across a knot's layers is not something one point can see.
    """
    q = b.prob.clamp_min(1e-30) ** (1.0 / vote_width**2)
    target = b.kpos[:, None, :, :] - b.xyz[:, :, None, :]
    err = torch.nn.functional.smooth_l1_loss(offset / scale, target / scale, reduction="none", beta=0.2).sum(-1)
    return (q * err).sum() / q.sum().clamp_min(1e-6)


def losses(net: KeypointNet, b: Batch, direction_weight: float, positive_weight: float = 0.0,
           offset_weight: float = 1.0, vote_width: float = 3.0) -> dict[str, torch.Tensor]:
    """Probability L2 (:func:`probability_loss`), the two L1 direction losses, and where the net
    has them, the axis-vote L1 and the position-vote :func:`offset_loss`."""
    out = net(b.xyz, b.feats)
    prob = probability_loss(out.prob, b.prob, positive_weight)
    z = (out.normal - b.z).abs().sum(-1).mean()
    x = (out.direction - b.x).abs().sum(-1).mean()
    total = prob + direction_weight * (z + x)
    terms = {"prob": prob, "z": z, "x": x}
    if out.vote_z is not None:
        # Votes count where the point is near the keypoint (its label probability), so each
        # keypoint's vote loss has the weight of one per-point direction loss.
        w = b.prob[..., None]  # (B, N, 5, 1)
        err = (out.vote_z - b.kz[:, None]).abs().sum(-1, keepdim=True) + (out.vote_x - b.kx[:, None]).abs().sum(-1, keepdim=True)
        vote = (w * err).sum() / w.sum().clamp_min(1e-6)
        total = total + direction_weight * vote
        terms["vote"] = vote
    if out.offset is not None:
        # The offset head reads detached features, so this term trains that head alone.
        terms["offset"] = offset_loss(out.offset, b, vote_width, net.cfg.offset_scale)
        total = total + offset_weight * terms["offset"]
    return {"total": total, **terms}


def train(net: KeypointNet, clouds, params: KeypointTrainParams, steps: int, seed: int, device: torch.device,
          desc: str = "train keypoints") -> list[dict[str, float]]:
    """Train ``net`` in place for ``steps`` Adam steps on ``clouds``; returns the loss history.

    The schedule starts afresh (warm-up, then cosine to 0) on every call, so a warm-started
    retrain is a short run of its own.
    """
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net.to(device).train()
    opt = torch.optim.Adam(net.parameters(), lr=params.lr)
    warm = max(1, int(round(params.warmup * steps)))

    def factor(k: int) -> float:
        if k < warm:
            return (k + 1) / warm
        return 0.5 * (1 + math.cos(math.pi * (k - warm) / max(1, steps - warm)))

    sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
    history = []
    colour = net.cfg.in_features > (clouds.hand is not None)  # the features are RGB, then the hand flag if any
    bar = tqdm(range(steps), desc=desc, leave=False)
    for k in bar:
        idx = rng.choice(len(clouds), min(params.batch, len(clouds)), replace=len(clouds) < params.batch)
        loss = losses(net, make_batch(clouds, idx, params, rng, colour, device), params.direction_weight,
                      params.positive_weight, params.offset_weight, params.vote_width)
        opt.zero_grad()
        loss["total"].backward()
        opt.step()
        sched.step()
        history.append({k2: v.item() for k2, v in loss.items()})
        if k % 10 == 0:
            bar.set_postfix(loss=f"{history[-1]['total']:.4f}")
    net.eval()
    return history


def save_checkpoint(path: str | Path, net: KeypointNet, params: KeypointNetParams, meta: dict) -> None:
    """Weights, the architecture's params and ``meta`` in one file, written atomically."""
    with atomic_path(path) as tmp:
        torch.save({"state_dict": net.state_dict(), "net": params.model_dump(mode="json"), "meta": meta}, tmp)


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> tuple[KeypointNet, KeypointNetParams, dict]:
    """The network (eval mode), its params and metadata saved by :func:`save_checkpoint`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"keypoint checkpoint {path} not found (run `dvc repro keypoints`)")
    blob = torch.load(path, map_location=device, weights_only=True)
    try:
        params = KeypointNetParams(**blob["net"])
        net = KeypointNet(net_config(params))
        net.load_state_dict(blob["state_dict"])
    except (KeyError, RuntimeError, ValueError) as e:
        raise ValueError(f"{path}: not a keypoint checkpoint of this version ({e})") from e
    return net.to(device).eval(), params, blob.get("meta", {})
