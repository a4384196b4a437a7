"""PROTOTYPE, not used by the pipeline: Hough votes for keypoint *positions*, for the narrow tip
under the demonstrator's hand (issue 5, Table 3).

Why: the paper's decoding (the top 5 % of points by p_k, weighted mean) can only put a keypoint
on cloud points near it. Where a hand hides the tip (Table 3 frames 20, 39, 58: the nearest cloud
point 3.7-6.1 cm from it) the peak lands on other visible cloth, 13-14 cm off
(docs/keypoints.md). VoteNet-style votes (Qi et al., ICCV 2019) let visible points farther along
the tie say where the tip is: each point predicts its offset to each keypoint, and a second,
wider probability q_k says which points' votes count.

What it adds, on a subclass of the pipeline's net (two more 1x1 heads on the shared layer):

* ``offset``: (N, 5, 3) m, point -> keypoint k; smooth L1 on offset / ``--scale`` (m), weighted
  by the wide label q_k, so points up to about ``--alpha`` sigma away along the tie learn it;
* ``wide``: (N, 5) sigmoid, label q_k = p_k ** (1 / alpha^2) = exp(-d^2 / 2 (alpha sigma)^2)
  (the same geodesic distance as p_k), positive-weighted L2 as p_k's.

It trains the chain Table 3 trains (the initial detector, 600 steps near frame 0's true shape,
then one 150-step warm-started retrain near t-1 per test frame, the pipeline's seeds and
clouds) and decodes every checkpoint on the test clouds both ways, so the comparison is paired:
``top5`` is the pipeline's decoding of the same trunk, ``vote*`` the votes.

    .venv/bin/python scripts/prototypes/position_votes.py --out .gpu/pv --prepare   # CPU: clouds, test pack
    .venv/bin/python scripts/prototypes/position_votes.py --out .gpu/pv             # train and decode
    ... --seed 1 --prepare; ... --seed 1 --device cuda                             # another draw, on a GPU

``--prepare`` needs the simulator, PyBullet and the recordings (after ``dvc repro segment``); the
training step needs only torch, numpy, pandas, pydantic and the cached ``clouds_<seed>_<frame>.npz``
and ``test.npz``, so it runs on the device machine (which lacks warp and fpsample).
``--baseline`` trains with the pipeline's losses only (the paired reference for z and x).

Measured 2026-12-17 (this 2-core box, CPU, ~25 min a run; docs/keypoints.md, "Position votes"):
position, top 5 % -> votes (pvote5), seeds 0 / 1 / 2: 0.0377 -> 0.0331, 0.0328 -> 0.0244,
0.0264 -> 0.0230 m (hidden keypoints 25-44 % lower, in view unchanged); but z against the
pipeline's training on the same batches: seed 0 15.4 -> 28.6 deg (15.4 is the 2-thread pipeline; the 1-thread baseline is 21.4), seed 2 50.4 -> 66.7 deg;
``--own-layer`` (seed 0) 0.0403 -> 0.0361 m, z 21.9 deg. Not adopted.
``--detach`` (2026-12-18; the trunk trains as the pipeline's, one thread): seeds 0 / 1 top 5 % ->
pvote5 0.0403 -> 0.0366, 0.0253 -> 0.0219 m, z and x unchanged: adopted as
``keypoints.net.position_votes`` (the pipeline's own offset head; this script keeps its own,
``poffset``, and turns the pipeline's off). ``--wide-axes`` did not help z (seed 0 21.4 -> 55-60 deg).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from torch import nn
from torch.nn import functional as F

import tiebot.nets.keypoint_train as kt
from tiebot.nets.pointnet2 import NUM_KEYPOINTS, KeypointNet, KeypointOutput

ALPHA, SCALE, WEIGHT = 3.0, 0.05, 1.0
OWN_LAYER = False  # --own-layer: offset and wide heads on a head layer of their own (not the axes' 64 channels)
DETACH = False  # --detach: the extra heads read detached features, so the trunk trains exactly as the pipeline's
WIDE_AXES = False  # --wide-axes: a third head, keypoint k's z and x axes as every point sees it, weighted by the wide q
BASELINE = False  # --baseline: the pipeline's losses only (the trunk trains as Table 3's; the extra heads stay untrained)


class VoteNet(KeypointNet):
    """The pipeline's net plus ``offset`` (5 x 3) and ``wide`` (5) heads."""

    def __init__(self, cfg=None):
        super().__init__(cfg)
        self.poffset = nn.Conv1d(self.cfg.head, NUM_KEYPOINTS * 3, 1)
        self.wide = nn.Conv1d(self.cfg.head, NUM_KEYPOINTS, 1)
        if OWN_LAYER:
            from tiebot.nets.pointnet2 import _mlp

            self.shared2 = _mlp([self.cfg.fp[-1][-1], self.cfg.head], nn.Conv1d)
        if WIDE_AXES:
            self.waxes = nn.Conv1d(self.cfg.head, NUM_KEYPOINTS * 6, 1)
        # The shared head layer's input and output, caught on the pipeline's own forward pass.
        self.shared.register_forward_hook(lambda m, i, o: setattr(self, "_h", (i[0], o)))

    def forward(self, xyz, feats=None):
        out = super().forward(xyz, feats)
        x, h = self._h
        if DETACH:  # no gradient from the votes into the trunk: z and x stay the pipeline's
            x, h = x.detach(), h.detach()
        if OWN_LAYER:
            h = self.shared2(x)
        out.offset = SCALE * self.poffset(h).transpose(1, 2).reshape(h.shape[0], h.shape[2], NUM_KEYPOINTS, 3)
        out.wide = torch.sigmoid(self.wide(h)).transpose(1, 2)
        if WIDE_AXES:
            v = F.normalize(self.waxes(h).transpose(1, 2).reshape(h.shape[0], h.shape[2], NUM_KEYPOINTS, 2, 3), dim=-1)
            out.wide_z, out.wide_x = v[..., 0, :], v[..., 1, :]
        return out


_losses = kt.losses


def losses(net, b, direction_weight, positive_weight=0.0, *_):
    terms = _losses(net, b, direction_weight, positive_weight)  # the pipeline's terms (its own offset head off)
    if BASELINE:
        return terms
    out = net._last  # set by the hook below: one forward pass per step
    q = b.prob.clamp_min(1e-30) ** (1.0 / ALPHA**2)
    wide = kt.probability_loss(out.wide, q, positive_weight)
    target = b.kpos[:, None, :, :] - b.xyz[:, :, None, :]  # (B, N, 5, 3)
    err = F.smooth_l1_loss(out.offset / SCALE, target / SCALE, reduction="none", beta=0.2).sum(-1)
    off = (q * err).sum() / q.sum().clamp_min(1e-6)
    terms["total"] = terms["total"] + wide + WEIGHT * off
    terms["wide"], terms["offset"] = wide, off
    if WIDE_AXES:  # the pipeline's vote loss, weighted by q instead of p
        w = q[..., None]
        err = (out.wide_z - b.kz[:, None]).abs().sum(-1, keepdim=True) + (out.wide_x - b.kx[:, None]).abs().sum(-1, keepdim=True)
        terms["wide_axes"] = (w * err).sum() / w.sum().clamp_min(1e-6)
        terms["total"] = terms["total"] + terms["wide_axes"]
    return terms


def _remember(module, inputs, output):
    module._last = output


def decode_votes(points, out, j, share, power, shift=None):
    """Keypoint j's position from the offset votes of the top ``share`` of points by q_j,
    weighted q**power; ``shift``: then mean-shift (3 rounds) over votes within ``shift`` m."""
    q = out["wide"][:, j]
    top = max(1, int(round(share * len(points))))
    idx = np.argpartition(-q, top - 1)[:top]
    votes = points[idx] + out["offset"][idx, j]
    w = q[idx] ** power
    p = w @ votes / w.sum()
    for _ in range(3 if shift else 0):
        near = np.linalg.norm(votes - p, axis=1) < shift
        if near.any():
            p = w[near] @ votes[near] / w[near].sum()
    return p


def decode_axes(out, key, j, share, power):
    """Keypoint j's (z, x) from the wide axis head, over the top ``share`` of points by ``out[key]``."""
    from tiebot.cloth.keypoint_frames import orthonormal_frame

    q = out[key][:, j]
    top = max(1, int(round(share * len(q))))
    idx = np.argpartition(-q, top - 1)[:top]
    w = q[idx] ** power
    f = orthonormal_frame(w @ out["wide_z"][idx, j], w @ out["wide_x"][idx, j])
    return f[:, 2], f[:, 0]


def variants(points, out, dec_params):
    """name -> (5, 3) decoded positions, and name -> (z, x) (5, 3) each for the axis variants."""
    from tiebot.perception.keypoints import decode

    base = decode(points, out["prob"], out["normal"], out["direction"], dec_params, (out["vote_z"], out["vote_x"]))
    res = {"top5": base.poses[:, :3, 3]}
    for share in (0.05, 0.1, 0.2):
        for power in (1, 4):
            res[f"vote{int(share * 100)}p{power}"] = np.array([decode_votes(points, out, j, share, power) for j in range(5)])
            res[f"vote{int(share * 100)}p{power}ms"] = np.array([decode_votes(points, out, j, share, power, 0.03) for j in range(5)])
    # top-5 % of p, their votes: the pipeline's points, voting
    pv = dict(out, wide=out["prob"])
    res["pvote5"] = np.array([decode_votes(points, pv, j, 0.05, 1) for j in range(5)])
    axes = {}
    if "wide_z" in out:
        for key, share, power in (("prob", 0.05, 1), ("wide", 0.05, 1), ("wide", 0.1, 1), ("wide", 0.2, 4)):
            zx = [decode_axes(out, key, j, share, power) for j in range(5)]
            axes[f"wax_{key[0]}{int(share * 100)}p{power}"] = (np.array([a for a, _ in zx]), np.array([b for _, b in zx]))
    return res, base, axes


def angle_deg(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1.0, 1.0)))


FIELDS = ("points", "colours", "prob", "z", "x", "poses")


def prepare(cfg, out: Path, seed: int) -> None:
    """Training clouds of the chain for ``seed`` and the test pack (needs the simulator, PyBullet,
    fpsample and the recordings: the CPU machine)."""
    from tiebot.cloth.template import load_template
    from tiebot.eval.keypoints import true_keypoint_poses
    from tiebot.eval.truth import demo_template, true_shape
    from tiebot.io.recording import read_recording
    from tiebot.perception.keypoints import sample_cloud
    from tiebot.real2sim.keypoint_retrain import KeypointTrainer
    from tiebot.stages.keypoint_table import test_frames, visible_keypoints
    from tiebot.stages.keypoints import frame_cloud, recording_camera

    ev = cfg.keypoints.eval
    truth, seg = read_recording(f"data/demo/{ev.case}.mcap"), read_recording(f"data/segment/{ev.case}.mcap")
    frames = test_frames(len(truth), ev.frames)
    tpl = load_template(Path("data/templates/tie.ply"))
    ttpl = demo_template(cfg, truth)
    pack = out / "test.npz"
    if not pack.is_file():
        test = {}
        for t in frames:
            pts, col = frame_cloud(seg, t)
            pts = np.asarray(pts, np.float64)
            idx = sample_cloud(pts, cfg.keypoints.net.points, np.random.default_rng(cfg.seed))
            true = true_keypoint_poses(ttpl, truth.frames[t].mesh_gt[0], tpl.uv[tpl.keypoints])
            test |= {f"points_{t}": pts[idx], f"colours_{t}": np.asarray(col)[idx], f"true_{t}": true, f"seen_{t}": visible_keypoints(pts, true)}
        np.savez_compressed(pack, frames=np.array(frames), **test)
    todo = [(i, t) for i, t in enumerate([0, *frames]) if not (out / f"clouds_{seed}_{t}.npz").is_file()]
    if not todo:
        return
    with KeypointTrainer(cfg, tpl, recording_camera(truth)) as tr:  # one set of simulator workers for every set
        for i, t in todo:
            cs, _, _ = tr.clouds_near(true_shape(ttpl, truth, max(t - 1, 0), tpl), cfg.keypoints.data.shapes, seed + i)
            np.savez_compressed(out / f"clouds_{seed}_{t}.npz", **{f: getattr(cs, f) for f in FIELDS})


def main():
    global ALPHA, WEIGHT, BASELINE, OWN_LAYER, DETACH, WIDE_AXES
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("/tmp/pv"), help="clouds, test pack and results")
    ap.add_argument("--seed", type=int, default=0, help="replaces params' seed (the pipeline's is 0)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--prepare", action="store_true", help="only make the clouds and the test pack (CPU machine)")
    ap.add_argument("--alpha", type=float, default=ALPHA)
    ap.add_argument("--weight", type=float, default=WEIGHT)
    ap.add_argument("--tag", default="")
    ap.add_argument("--baseline", action="store_true", help="train with the pipeline's losses only (its z and x, paired)")
    ap.add_argument("--own-layer", action="store_true", help="offset and wide heads on their own head layer")
    ap.add_argument("--detach", action="store_true", help="the extra heads on detached features (the trunk trains as --baseline)")
    ap.add_argument("--wide-axes", action="store_true", help="a wide axis head too (z, x as far points see them)")
    ap.add_argument("--quick", action="store_true", help="3 steps per training: a smoke test of the script")
    a = ap.parse_args()
    ALPHA, WEIGHT, BASELINE, OWN_LAYER, DETACH, WIDE_AXES = a.alpha, a.weight, a.baseline, a.own_layer, a.detach, a.wide_axes
    a.out.mkdir(parents=True, exist_ok=True)
    from tiebot.config import load
    from tiebot.real2sim.keypoint_data import CloudSet

    cfg = load("params.yaml")
    cfg = cfg.model_copy(update={"seed": a.seed})
    if a.prepare:
        prepare(cfg, a.out, a.seed)
        return
    dev = torch.device(a.device)
    test = np.load(a.out / "test.npz")
    frames = [int(t) for t in test["frames"]]
    plan = [(0, a.seed)] + [(t, a.seed + 1 + i) for i, t in enumerate(frames)]  # (test frame, seed); 0: the initial detector
    sets = []
    for t, _ in plan:
        z = np.load(a.out / f"clouds_{a.seed}_{t}.npz")
        sets.append(CloudSet(*(z[f] for f in FIELDS)))
    kt.losses = losses  # the batches carry the keypoint positions (kpos) since the pipeline adopted the votes
    torch.manual_seed(a.seed)
    net = VoteNet(kt.net_config(cfg.keypoints.net.model_copy(update={"position_votes": False})))
    net.register_forward_hook(_remember)

    rows = []
    for (t, seed), cs in zip(plan, sets):
        steps = cfg.keypoints.train.steps if t == 0 else cfg.keypoints.train.retrain_steps
        steps = 3 if a.quick else steps
        hist = kt.train(net, cs, cfg.keypoints.train, steps, seed, dev, f"train {t}")
        print(f"frame {t}: last losses", {k: round(v, 4) for k, v in hist[-1].items()}, flush=True)
        if t == 0:
            continue
        pts, col, true, seen = (test[f"{k}_{t}"] for k in ("points", "colours", "true", "seen"))
        with torch.no_grad():
            c = kt.centre(pts)
            o = net(torch.as_tensor((pts - c)[None], dtype=torch.float32, device=dev), torch.as_tensor(col[None], dtype=torch.float32, device=dev))
        keys = ("prob", "normal", "direction", "vote_z", "vote_x", "offset", "wide") + (("wide_z", "wide_x") if WIDE_AXES else ())
        out = {k: getattr(o, k)[0].cpu().numpy().astype(np.float64) for k in keys}
        res, base, axes = variants(pts, out, cfg.keypoints.decode)
        z_base, x_base = angle_deg(base.poses[:, :3, 2], true[:, :3, 2]), angle_deg(base.poses[:, :3, 0], true[:, :3, 0])
        for name, (az, ax) in axes.items():  # axis variants: the pipeline's positions
            res[name] = (base.poses[:, :3, 3], angle_deg(az, true[:, :3, 2]), angle_deg(ax, true[:, :3, 0]))
        for name, pos in res.items():
            pos, z_err, x_err = pos if isinstance(pos, tuple) else (pos, z_base, x_base)
            err = np.linalg.norm(pos - true[:, :3, 3], axis=1)
            rows += [dict(seed=a.seed, alpha=ALPHA, weight=WEIGHT, frame=t, keypoint=k, visible=bool(seen[k]), decode=name,
                          position=float(err[k]), z=float(z_err[k]), x=float(x_err[k])) for k in range(5)]
    df = pd.DataFrame(rows)
    df.to_csv(a.out / f"position_votes_{a.seed}{a.tag}.csv", index=False)
    pd.set_option("display.width", 220)
    print(f"RESULT seed {a.seed} alpha {ALPHA} weight {WEIGHT}")
    print(df.groupby("decode").position.mean().sort_values().round(4).to_string())
    print("in view:", df[df.visible].groupby("decode").position.mean().round(4).to_dict())
    print(df[df.decode.isin(["top5", "vote10p1", "vote10p1ms", "vote20p4ms"])].pivot_table(index=["frame", "keypoint"], columns="decode", values="position").round(3))
    print("angles (vote axes, the pipeline's decoding):", df[df.decode == "top5"][["z", "x"]].mean().round(2).to_dict())
    print("angles by decoding:", df.groupby("decode")[["z", "x"]].mean().round(2).to_string())


if __name__ == "__main__":
    main()
