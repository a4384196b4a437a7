"""Oriented keypoints from a point cloud: run the detector and decode its per-point output.

Decoding follows TieBot's appendix: for each keypoint take the top ``top_share`` of points by
predicted probability, renormalise their probabilities and take the weighted mean position;
the keypoint's z axis (normal) and x axis (midline direction) average the predictions of its
neighbours, then are made orthonormal (y = z × x). The neighbours are, by default, those same
top points weighted by p**16 (``axes: top``), or every point within ``axis_radius``
(``axes: ball``): in a knot the ball reaches other layers (measured on Table 3's checkpoints:
z / x 22.9° / 27.9° with the 3 cm ball, 19.6° / 22.7° with p**16; docs/keypoints.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial import cKDTree

from tiebot.cloth.keypoint_frames import orthonormal_frame
from tiebot.config import KeypointDecodeParams, KeypointNetParams
from tiebot.nets.keypoint_train import centre
from tiebot.nets.pointnet2 import KeypointNet
from tiebot.perception.keypoint_ruler import ruler_positions


class KeypointError(ValueError):
    """A cloud the detector cannot work on (too few points, wrong shape)."""


@dataclass
class Keypoints:
    """Decoded keypoints: ``poses`` (5, 4, 4) in the cloud's frame (columns x, y, z, position)
    and ``scores`` (5,), the mean probability of the points each was decoded from."""

    poses: np.ndarray
    scores: np.ndarray


def decode(points: np.ndarray, prob: np.ndarray, normal: np.ndarray, direction: np.ndarray,
           params: KeypointDecodeParams, votes: tuple[np.ndarray, np.ndarray] | None = None,
           offsets: np.ndarray | None = None, arc: np.ndarray | None = None, cloth: np.ndarray | None = None) -> Keypoints:
    """Keypoint poses from per-point predictions.

    Args:
        points: (N, 3) positions, m.
        prob: (N, K) keypoint probabilities.
        normal, direction: (N, 3) predicted z and x axes.
        votes: (N, K, 3) twice, each point's prediction of keypoint k's z and x axes (the
            vote head); needed by ``axes: vote``.
        offsets: (N, K, 3) m, each point's prediction of keypoint k's position minus its own
            (the position-vote head); needed by ``position: vote``, where the keypoint is the
            weighted mean of the top share's votes instead of the top share's own positions.
        arc: (K,) m, the keypoints' arc lengths along the template's midline; needed by
            ``position: ruler`` (:mod:`tiebot.perception.keypoint_ruler`).
        cloth: (N,) bool, the cloth's points (the others are the hand's, ``keypoints.net.hand``);
            the ruler measures along the cloth only. ``None``: all are the cloth's.
    """
    n, k = prob.shape
    top = max(1, int(round(params.top_share * n)))
    if params.axes == "vote" and votes is None:
        raise KeypointError("decode axes 'vote' needs a detector trained with keypoints.net.votes")
    if params.position == "vote" and offsets is None:
        raise KeypointError("decode position 'vote' needs a detector trained with keypoints.net.position_votes")
    if params.position == "ruler" and (arc is None or len(arc) != k):
        raise KeypointError(f"decode position 'ruler' needs the template's {k} keypoint arc lengths (KeypointDetector keypoint_arc)")
    tree = cKDTree(points) if params.axes == "ball" else None
    poses = np.tile(np.eye(4), (k, 1, 1))
    scores = np.zeros(k)
    for j in range(k):
        idx = np.argpartition(-prob[:, j], top - 1)[:top]
        w = prob[idx, j].astype(np.float64)
        w = w / w.sum() if w.sum() > 0 else np.full(top, 1.0 / top)
        # Votes let the cloth beside a hidden keypoint place it; the top points alone can only
        # put it on visible cloth (docs/keypoints.md, "Position votes").
        p = w @ (points[idx] + offsets[idx, j]) if params.position == "vote" else w @ points[idx]
        if params.axes in ("top", "vote"):
            # The top points are the ones geodesically near the keypoint; a ball around p also
            # takes points of other layers of a knot (docs/keypoints.md, "What limits it").
            a = prob[idx, j].astype(np.float64) ** params.axis_power
            a = a / a.sum() if a.sum() > 0 else np.full(top, 1.0 / top)
            z, x = (a @ votes[0][idx, j], a @ votes[1][idx, j]) if params.axes == "vote" else (a @ normal[idx], a @ direction[idx])
        else:
            near = tree.query_ball_point(p, params.axis_radius)
            near = np.asarray(near if len(near) else idx, dtype=np.int64)
            z, x = normal[near].mean(0), direction[near].mean(0)
        poses[j, :3, :3] = orthonormal_frame(z, x)
        poses[j, :3, 3] = p
        scores[j] = float(prob[idx, j].mean())
    if params.position == "ruler":
        on = slice(None) if cloth is None else np.asarray(cloth, bool)
        poses[:, :3, 3], _ = ruler_positions(points[on], prob[on], poses[:, :3, 3], np.asarray(arc, np.float64), params.ruler_tau,
                                             top, params.ruler_neighbours, params.ruler_edge)
    return Keypoints(poses, scores)


def sample_cloud(points: np.ndarray, count: int, rng: np.random.Generator, random_start: bool = False) -> np.ndarray:
    """Indices of ``count`` points of a cloud (N, 3): farthest-point samples, so the net sees an
    even coverage whatever the pixel density; all points (and random repeats) when N <= count.

    Training and inference sample alike; training starts the sampling at a random point
    (``random_start``), inference at the first, so it is deterministic.
    """
    n = len(points)
    if n < 16:
        raise KeypointError(f"a cloud of {n} points is too small for keypoint detection")
    if n <= count:
        return np.r_[np.arange(n), rng.choice(n, count - n)] if n < count else np.arange(n)
    import fpsample

    start = int(rng.integers(n)) if random_start else 0
    h = min(7, int(np.log2(n)))  # the kd-tree's height must fit the cloud (2**h <= N; 7 for every cloud of 128 or more)
    return fpsample.bucket_fps_kdline_sampling(np.asarray(points, np.float32), count, h=h, start_idx=start).astype(np.int64)


def sample_cloth_and_hand(points: np.ndarray, hand: np.ndarray, count: int, hand_count: int, rng: np.random.Generator,
                          random_start: bool = False) -> np.ndarray:
    """Indices of ``count`` cloth points and then ``hand_count`` hand points of one cloud (N, 3),
    each set farthest-point sampled on its own (:func:`sample_cloud`); with ``hand_count`` 0, the
    whole cloud as one pool of ``count`` (``keypoints.net.hand_points`` 0, the default). Training
    and the detector both sample through here.

    Why apart: sampled as one pool, a hand of 1,900 points beside 3,400 of cloth takes a third of
    the samples, and the cloth's keypoints in view lose accuracy with the density
    (docs/keypoints.md, "The hand as input"). Where fewer than 16 hand points are seen they are
    repeated; where none is, the first cloth samples fill the hand's places (flagged as cloth by
    the caller), so every cloud has ``count + hand_count`` points.

    Args:
        hand: (N,) bool, True on the hand's points.
    """
    if not hand_count:
        return sample_cloud(points, count, rng, random_start)
    hand = np.asarray(hand, bool)
    cloth_idx, hand_idx = np.flatnonzero(~hand), np.flatnonzero(hand)
    picked = cloth_idx[sample_cloud(points[cloth_idx], count, rng, random_start)]
    if len(hand_idx) >= 16:
        extra = hand_idx[sample_cloud(points[hand_idx], hand_count, rng, random_start)]
    elif len(hand_idx):
        extra = hand_idx[rng.choice(len(hand_idx), hand_count)]
    else:
        extra = picked[np.arange(hand_count) % len(picked)]
    return np.r_[picked, extra]


class KeypointDetector:
    """A trained :class:`KeypointNet` and its decoding, for world-frame clouds.

    Args:
        net: the network (see :func:`tiebot.nets.keypoint_train.load_checkpoint`); moved to
            ``device`` in place, as :meth:`torch.nn.Module.to` does.
        net_params: its input size and features.
        decode_params: decoding settings.
        seed: seeds the subsampling of large clouds.
        keypoint_arc: (K,) m, the keypoints' arc lengths along the template's midline
            (:meth:`~tiebot.cloth.template.ClothTemplate.keypoint_arclength`); needed by
            ``decode_params.position: ruler``.
    """

    def __init__(self, net: KeypointNet, net_params: KeypointNetParams, decode_params: KeypointDecodeParams,
                 device: torch.device | str = "cpu", seed: int = 0, keypoint_arc: np.ndarray | None = None):
        self.device, self.seed = torch.device(device), seed
        # The detector owns its device: a checkpoint loads on the CPU, a net may come off a GPU trainer.
        self.net, self.net_params, self.decode_params = net.to(self.device).eval(), net_params, decode_params
        self.keypoint_arc = None if keypoint_arc is None else np.asarray(keypoint_arc, np.float64)

    def sample(self, points: np.ndarray, hand: np.ndarray | None = None) -> np.ndarray:
        """Indices of the points fed to the net (:func:`sample_cloth_and_hand`, first point first);
        ``hand``: (N,) bool, True on the hand's points (None: none)."""
        return sample_cloth_and_hand(points, hand, self.net_params.points, self.net_params.hand_points,
                                     np.random.default_rng(self.seed))

    @torch.no_grad()
    def predict(self, points: np.ndarray, colours: np.ndarray | None = None,
                hand: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[Keypoints, dict[str, np.ndarray]]:
        """Keypoints of a world cloud (N, 3) m with colours (N, 3) in [0, 1] (needed when the net
        uses colour); also the per-point outputs on the sampled points (``cloth``: which of them
        are the cloth's).

        Args:
            hand: the demonstrator's hand in the same view, points (H, 3) m and colours (H, 3)
                (:func:`tiebot.perception.hand.frame_hand`; H may be 0); needed by a detector
                trained with ``keypoints.net.hand``, ignored by others.
        """
        points = np.asarray(points, np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise KeypointError(f"points must be (N, 3), got {points.shape}")
        if self.net_params.colour and (colours is None or len(colours) != len(points)):
            raise KeypointError("this detector takes colours: pass (N, 3) RGB in [0, 1] with the points")
        flag = np.zeros(len(points))
        if self.net_params.hand:
            if hand is None:
                raise KeypointError("this detector takes the hand's points (keypoints.net.hand): pass hand=(points, colours), "
                                    "empty where no hand is seen (tiebot.perception.hand.frame_hand)")
            hp, hc = np.asarray(hand[0], np.float64).reshape(-1, 3), np.asarray(hand[1], np.float64).reshape(-1, 3)
            points, flag = np.concatenate([points, hp]), np.r_[flag, np.ones(len(hp))]
            colours = None if colours is None else np.concatenate([np.asarray(colours, np.float64), hc])
        idx = self.sample(points, flag > 0)
        pts = points[idx]
        c = centre(pts)
        xyz = torch.as_tensor((pts - c)[None], dtype=torch.float32, device=self.device)
        feats = [np.asarray(colours)[idx]] if self.net_params.colour else []
        if self.net_params.hand:
            feats.append(flag[idx, None])
        feats = torch.as_tensor(np.concatenate(feats, axis=1)[None], dtype=torch.float32, device=self.device) if feats else None
        out = self.net(xyz, feats)
        arr = {k: getattr(out, k)[0].cpu().numpy().astype(np.float64) for k in ("prob", "normal", "direction")}
        votes = None
        if out.vote_z is not None:
            arr["vote_z"], arr["vote_x"] = (getattr(out, k)[0].cpu().numpy().astype(np.float64) for k in ("vote_z", "vote_x"))
            votes = (arr["vote_z"], arr["vote_x"])
        if out.offset is not None:
            arr["offset"] = out.offset[0].cpu().numpy().astype(np.float64)
        cloth = flag[idx] == 0
        kp = decode(pts, arr["prob"], arr["normal"], arr["direction"], self.decode_params, votes, arr.get("offset"), self.keypoint_arc,
                    cloth)
        return kp, {"points": pts, "cloth": cloth, **arr}
