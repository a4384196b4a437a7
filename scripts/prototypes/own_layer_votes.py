"""PROTOTYPE, not used by the pipeline: position votes trained *through the trunk* on a head
layer of their own, against the pipeline's net (votes on detached features), on the cached
clouds of Table 3's chain (issue 5).

Why: the pipeline's offset head reads detached features, so it cannot shape the trunk, and its
votes gain little on the hidden tips (docs/keypoints.md, "Position votes"). Trained through
the shared head layer the votes gained more (hidden 0.080 -> 0.053 m over three seeds) but
cost z (they compete for the axes' 64 channels); one run with a layer of their own (seed 0)
kept z (21.9 against 21.4 deg) and the hidden gain. This measures that on more seeds, paired
with the pipeline's net on the same clouds and batches, and leaves the decoding to
``decode_dumps`` (the ruler and hybrids need scipy, on the CPU machine).

    # device machine (torch, numpy, pydantic): clouds cached by position_votes.py --prepare
    python scripts/prototypes/own_layer_votes.py train --clouds .gpu/pv --seed 0 --mode own --device cuda --out $OUT
    # CPU machine
    .venv/bin/python scripts/prototypes/own_layer_votes.py decode --dumps <dir>

Measured 2026-12-18 (this 2-core box, CPU, one thread a run, two runs beside ``dvc repro``;
the GPU could not be started in six tries; docs/keypoints.md, "Position votes on a layer of
their own"): ``pipeline`` with seed 0 reproduces session 21's one-thread ``--detach`` run
(top 5 % 0.0403 m, z 21.35 deg). Mean position over Table 3's 20 keypoints, pipeline -> own,
decoding ``ruler``: seed 0 0.0273 -> 0.0262, seed 1 0.0209 -> 0.0249; ``ruler_vote``: 0.0257 ->
0.0227, 0.0186 -> 0.0210; z 21.3 -> 19.2, 21.0 -> 23.5 deg. No consistent gain: not adopted.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

FIELDS = ("points", "colours", "prob", "z", "x", "poses")


@dataclass
class Clouds:
    """The fields of :class:`tiebot.real2sim.keypoint_data.CloudSet` that training reads (that
    module imports the simulator, which the device machine lacks)."""

    points: np.ndarray
    colours: np.ndarray
    prob: np.ndarray
    z: np.ndarray
    x: np.ndarray
    poses: np.ndarray
    hand: None = None

    def __len__(self) -> int:
        return len(self.points)


def build(cfg, mode: str):
    import tiebot.nets.keypoint_train as kt
    from tiebot.nets.pointnet2 import KeypointNet, _mlp

    class OwnLayerNet(KeypointNet):
        """The pipeline's net; the offset head reads a head layer of its own, not detached."""

        def __init__(self, c):
            super().__init__(c)
            self.shared2 = _mlp([self.shared[0].in_channels, self.cfg.head], torch.nn.Conv1d)
            self.shared.register_forward_hook(lambda m, i, o: setattr(self, "_x", i[0]))

        def forward(self, xyz, feats=None):
            out = super().forward(xyz, feats)
            h2 = self.shared2(self._x)
            out.offset = self.cfg.offset_scale * self.offset(h2).transpose(1, 2).reshape(h2.shape[0], h2.shape[2], 5, 3)
            return out

    nc = kt.net_config(cfg.keypoints.net)
    return OwnLayerNet(nc) if mode == "own" else KeypointNet(nc)


def train(a) -> None:
    import tiebot.nets.keypoint_train as kt
    from tiebot.config import load
    
    cfg = load("params.yaml").model_copy(update={"seed": a.seed})
    dev = torch.device(a.device)
    test = np.load(a.clouds / "test.npz")
    frames = [int(t) for t in test["frames"]]
    plan = [(0, a.seed)] + [(t, a.seed + 1 + i) for i, t in enumerate(frames)]  # as keypoint_table's chain
    torch.manual_seed(a.seed)
    net = build(cfg, a.mode)
    tp = cfg.keypoints.train
    dump = {}
    for t, seed in plan:
        z = np.load(a.clouds / f"clouds_{a.seed}_{t}.npz")
        cs = Clouds(*(z[f] for f in FIELDS))
        steps = 2 if a.smoke else (tp.steps if t == 0 else tp.retrain_steps) * a.budget
        t0 = time.perf_counter()
        hist = kt.train(net, cs, tp, steps, seed, dev, f"{a.mode} {a.seed} train {t}")
        if dev.type == "cuda":
            torch.cuda.synchronize()
        print(f"{a.mode} seed {a.seed} frame {t}: {steps} steps in {time.perf_counter() - t0:.2f} s on {dev}, last",
              {k: round(v, 4) for k, v in hist[-1].items()}, flush=True)
        if t == 0:
            continue
        pts, col = test[f"points_{t}"], test[f"colours_{t}"]
        with torch.no_grad():
            c = kt.centre(pts)
            o = net(torch.as_tensor((pts - c)[None], dtype=torch.float32, device=dev),
                    torch.as_tensor(col[None], dtype=torch.float32, device=dev))
        for k in ("prob", "normal", "direction", "vote_z", "vote_x", "offset"):
            dump[f"{k}_{t}"] = getattr(o, k)[0].cpu().numpy()
    a.out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(a.out / f"out_{a.mode}_b{a.budget}_{a.seed}.npz", frames=np.array(frames), **dump)


def decode_dumps(a) -> None:
    import pandas as pd
    from scipy.spatial import cKDTree

    from tiebot.cloth.template import load_template
    from tiebot.config import load
    from tiebot.eval.keypoints import pose_errors
    from tiebot.perception.keypoint_ruler import ruler_positions
    from tiebot.perception.keypoints import decode

    cfg = load("params.yaml")
    arc = load_template(Path("data/templates/tie.ply")).keypoint_arclength()
    test = np.load(a.clouds / "test.npz")
    dp = cfg.keypoints.decode
    rows = []
    for f in sorted(a.dumps.glob("out_*.npz")):
        _, mode, budget, seed = f.stem.split("_")
        d = np.load(f)
        for t in d["frames"]:
            pts, true, seen = test[f"points_{t}"].astype(np.float64), test[f"true_{t}"], test[f"seen_{t}"]
            o = {k: d[f"{k}_{t}"].astype(np.float64) for k in ("prob", "normal", "direction", "vote_z", "vote_x", "offset")}
            args = (pts, o["prob"], o["normal"], o["direction"])
            votes = (o["vote_z"], o["vote_x"])
            # The axes do not depend on the position decoding: every variant keeps ruler's.
            ruler = decode(*args, dp, votes, o["offset"], arc).poses  # the pipeline's decoding
            top = decode(*args, dp.model_copy(update={"position": "top"}), votes, o["offset"], arc).poses[:, :3, 3]
            vote = decode(*args, dp.model_copy(update={"position": "vote"}), votes, o["offset"], arc).poses[:, :3, 3]
            n_top = max(1, int(round(dp.top_share * len(pts))))
            # the ruler measured from the vote positions: votes where it cannot reach
            ruler_vote, _ = ruler_positions(pts, o["prob"], vote, arc, dp.ruler_tau, n_top, dp.ruler_neighbours, dp.ruler_edge)
            # the vote only where it lands off the sampled cloud (the keypoint is hidden)
            off = cKDTree(pts).query(vote)[0]
            pos = {"top": top, "vote": vote, "ruler": ruler[:, :3, 3], "ruler_vote": ruler_vote,
                   "ruler_offcloud": np.where((off > 0.015)[:, None], vote, ruler[:, :3, 3])}
            for name, p in pos.items():
                poses = ruler.copy()
                poses[:, :3, 3] = p
                err = pose_errors(poses, true)
                rows += [dict(mode=mode, budget=budget, seed=int(seed), frame=int(t), k=k, seen=bool(seen[k]), decode=name,
                              position=err["position"][k], z=err["z"][k], x=err["x"][k]) for k in range(5)]
    df = pd.DataFrame(rows)
    df.to_csv(a.dumps / "decoded.csv", index=False)
    pd.set_option("display.width", 250)
    g = df.groupby(["mode", "budget", "decode", "seed"])
    tab = pd.concat([g.position.mean().rename("all"), df[df.seen].groupby(["mode", "budget", "decode", "seed"]).position.mean().rename("seen"),
                     df[~df.seen].groupby(["mode", "budget", "decode", "seed"]).position.mean().rename("hidden"), g.z.mean(), g.x.mean()], axis=1)
    print(tab.round(4).to_string())
    print(tab.groupby(level=[0, 1, 2]).mean().round(4).to_string())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=("train", "decode"))
    ap.add_argument("--clouds", type=Path, default=Path(".gpu/pv"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mode", choices=("pipeline", "own"), default="own")
    ap.add_argument("--budget", type=int, default=1, help="steps x this")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--smoke", action="store_true", help="2 steps per training: a test of the script")
    ap.add_argument("--out", type=Path, default=Path("/tmp/olv"))
    ap.add_argument("--dumps", type=Path, default=Path("/tmp/olv"))
    a = ap.parse_args()
    train(a) if a.what == "train" else decode_dumps(a)


if __name__ == "__main__":
    main()
