"""PROTOTYPE, not used by the pipeline: does the keypoint retrain's budget limit Table 3?

For one test frame t of Table 3 (knot), the retrain is redone near the true shape of t-1 from
the iterative chain's previous checkpoint (as `keypoint_table` does), with ``--shapes`` shapes
and ``--steps`` steps, and the detector is scored on frame t's segmented cloud and on its own
training clouds (the fit: is it underfitting, or failing to generalise?).

Measured 2026-12-16 (frame 58; H200 unless said; "clean" = the true frame-58 shape rendered as
training clouds are, "demo" = the segment stage's cloud; position m / z° / x°):

* Table 3's own iterative_0058.pt (16 shapes, 150 steps, hole occlusion): clean 0.0084 / 17.0 /
  27.5, demo 0.0686 / 13.8 / 61.6: the shape gap is small, the demo's clouds are the problem.
* Same 16 shapes rendered with the demo's hand at the controls (then a ``--hand`` copy of
  render_clouds here; since c280100 what keypoint_data.render_clouds does, so `make` now renders
  hands and the hole results need the code before c280100): demo 0.0322 / 30.5 / 51.4 (CPU), 0.0355 / 34.1 / 49.9 (H200).
* Budget, hole data: 144 clouds x 1500 steps: clean 0.0086 / 7.7 / 16.8, own training clouds
  0.0085 / 17.2 / 17.2, demo 0.063 / 26.4 / 47.5. A finer first level (512 centres, 2 cm), fresh:
  clean 0.0072 / 20.4 / 19.8 against 0.0062 / 9.4 / 18.2 for the default net, fresh: no gain.
* Frame 78, 144 x 1500: demo 0.0111 / 26.3 / 27.6; even its own training clouds are at z 31°.
* Spread: another 16 hand shapes (the first 48 clouds of a 48-shape hand set, warm start from
  the new chain's iterative_0039.pt, CPU): demo 0.0638 / 20.6 / 40.7; all 144 of its clouds x
  600 steps: 0.0318 / 24.1 / 38.8. With the hole, 144 x 1500 (H200) stayed at 0.063 on the demo.
* Budget, hand data (2026-12-16, H100): all 144 hand clouds x 1,500 steps from the warm start:
  demo 0.0328 / 32.2 / 38.5 and, a second identical call (CUDA is not deterministic),
  0.0376 / 40.0 / 41.5; fresh 0.0352 / 32.7 / 38.0. The 600 CPU steps gave 0.0318 / 24.1 / 38.8:
  more steps do not help on the demo's cloud; the net fits its own training clouds to z 16-17°,
  x 18-19°, about the 3 cm ball's decoding floor (oracle below).
* Decoding of the same outputs (``--variants``; the 1,500-step hand net, z° / x°): train-fit
  ball 3 cm 16.5 / 18.9, top 5 % weighted p^16 15.0 / 13.6; demo 40.0 / 41.5 against
  17.3 / 21.3 (5 keypoints). Over Table 3's own checkpoints p^16 gave 19.6 / 22.7 against
  22.9 / 27.9: adopted as ``keypoints.decode.axes: top``.
* Retrain training time, 150 steps: 9.8 s H200, 219-352 s on this 2-core box (loaded);
  1,500 steps 88-94 s on an H100.

Two halves, so that the training can run on a GPU machine without PyBullet or Newton:

    python scripts/prototypes/kp_budget.py make 58 --shapes 48 --out /tmp/kp58.npz   # CPU: simulate + render
    python scripts/prototypes/kp_budget.py fit /tmp/kp58.npz --steps 450 --device cuda  # train + score
    python scripts/prototypes/kp_budget.py oracle /tmp/kp58.npz   # decoding the true labels
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from proto_common import tie_arc  # noqa: E402 (this folder is first on sys.path when run as a script)


def make(args) -> None:
    from tiebot.cloth.template import load_template
    from tiebot.config import load
    from tiebot.eval.keypoints import true_keypoint_poses
    from tiebot.eval.truth import demo_template, true_shape
    from tiebot.io.recording import read_recording
    from tiebot.real2sim.keypoint_retrain import KeypointTrainer
    from tiebot.stages.keypoint_table import test_frames
    from tiebot.stages.keypoints import frame_cloud, recording_camera

    cfg = load("params.yaml")
    ev = cfg.keypoints.eval
    tpl = load_template("data/templates/tie.ply")
    truth, seg = read_recording(f"data/demo/{ev.case}.mcap"), read_recording(f"data/segment/{ev.case}.mcap")
    truth_tpl = demo_template(cfg, truth)
    frames = test_frames(len(truth), ev.frames)
    t = args.frame
    i = frames.index(t)
    warm = "models/keypoints/initial.pt" if i == 0 else f"models/keypoints/table3/iterative_{frames[i - 1]:04d}.pt"
    points, colours = frame_cloud(seg, t)
    true = true_keypoint_poses(truth_tpl, truth.frames[t].mesh_gt[0], tpl.uv[tpl.keypoints])
    with KeypointTrainer(cfg, tpl, recording_camera(truth)) as trainer:
        t0 = time.perf_counter()
        if args.reuse:  # keep the training clouds of an earlier `make`, redo the test sets only
            old = np.load(args.out)
            clouds, sim_s, render_s = _Clouds(**{k: old[k] for k in ("points", "colours", "prob", "z", "x", "poses")}), 0.0, 0.0
        else:
            clouds, sim_s, render_s = trainer.clouds_near(true_shape(truth_tpl, truth, t - 1, tpl), args.shapes, seed=cfg.seed + 1 + i)
        idx = trainer.detector(trainer.new_net(0)).sample(points)
        # The test shape itself, rendered as the training clouds are (no hand, no segmentation):
        # tells a shape gap (t-1's neighbourhood misses t) from a domain gap (demo cloud vs renders).
        from tiebot.real2sim.keypoint_data import Shapes, render_clouds

        test_shape = true_shape(truth_tpl, truth, t, tpl)
        clean = render_clouds(tpl, Shapes(np.repeat(test_shape[None], 4, 0), np.full((4, 1, 3), np.nan)), trainer.camera,
                              cfg.keypoints.data, cfg.keypoints.net.points, cfg.render, seed=12345)
    np.savez_compressed(args.out, points=clouds.points, colours=clouds.colours, prob=clouds.prob, z=clouds.z, x=clouds.x,
                        poses=clouds.poses, test_points=points[idx], test_colours=colours[idx], test_true=true,
                        clean_points=clean.points, clean_colours=clean.colours, clean_poses=clean.poses,
                        warm=np.frombuffer(open(warm, "rb").read(), np.uint8), seed=cfg.seed + 1 + i)
    print(f"RESULT make frame {t} shapes {args.shapes} clouds {len(clouds)} sim {sim_s:.1f} s render {render_s:.1f} s "
          f"total {time.perf_counter() - t0:.1f} s -> {args.out}")


class _Clouds:
    """CloudSet's fields (its module imports Newton, which a GPU host running only `fit` may lack)."""

    def __init__(self, **fields):
        self.__dict__.update(fields)

    def __len__(self) -> int:
        return len(self.points)


def fit(args) -> None:
    from tiebot.config import load
    from tiebot.nets.keypoint_train import load_checkpoint, train
    from tiebot.perception.keypoints import KeypointDetector

    # A copy of tiebot.eval.keypoints.pose_errors: its module imports Open3D (via cloth.material).
    def angle(a, b):
        return np.degrees(np.arccos(np.clip((a * b).sum(-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1), -1, 1)))

    def pose_errors(p, t):
        return {"position": np.linalg.norm(p[:, :3, 3] - t[:, :3, 3], axis=1), "z": angle(p[:, :3, 2], t[:, :3, 2]),
                "x": angle(p[:, :3, 0], t[:, :3, 0])}

    d = np.load(args.data)
    cfg = load("params.yaml")
    tp = cfg.keypoints.train.model_copy(update={k: v for k, v in (("lr", args.lr), ("direction_weight", args.direction_weight)) if v is not None})
    n = args.clouds or len(d["points"])
    clouds = _Clouds(**{k: d[k][:n] for k in ("points", "colours", "prob", "z", "x", "poses")})
    dev = torch.device(args.device)
    Path("/tmp/_warm.pt").write_bytes(d["warm"].tobytes())  # the checkpoint's own bytes, as `make` stored them
    net, net_params, _ = load_checkpoint(args.model or "/tmp/_warm.pt", dev)
    if args.fresh:
        from tiebot.nets.keypoint_train import net_config
        from tiebot.nets.pointnet2 import KeypointNet

        if args.net:  # e.g. '{"sa": [[512, 0.02, 32, [32, 32, 64]], ...], "fp": [...]}'
            import json

            net_params = net_params.model_copy(update=json.loads(args.net))
        torch.manual_seed(0)
        net = KeypointNet(net_config(net_params)).to(dev)
    # Inference on pre-sampled clouds: the detector samples nothing when N == points.
    det = KeypointDetector(net, net_params, cfg.keypoints.decode, dev, keypoint_arc=tie_arc())

    def report(line: str) -> None:
        print(line, flush=True)
        if args.log:
            with open(args.log, "a") as fh:
                fh.write(line + "\n")

    def score(tag: str) -> None:
        e = pose_errors(det.predict(d["test_points"], d["test_colours"])[0].poses, d["test_true"])
        def over(pts, cols, poses):
            errs = [pose_errors(det.predict(pts[j], cols[j])[0].poses, poses[j]) for j in range(len(pts))]
            return {k: np.concatenate([x[k] for x in errs]) for k in ("position", "z", "x")}

        own = over(clouds.points[::max(1, len(clouds) // 12)], clouds.colours[::max(1, len(clouds) // 12)], clouds.poses[::max(1, len(clouds) // 12)])
        txt = lambda o: " ".join(f"{k} {o[k].mean():.4g}/{np.median(o[k]):.3g}" for k in o)  # noqa: E731
        line = (f"RESULT {tag} | test {txt(e)} | per kp pos {np.round(e['position'], 3).tolist()} z {np.round(e['z'], 0).tolist()} "
                f"x {np.round(e['x'], 0).tolist()} | train-fit (mean/median) {txt(own)}")
        if "clean_points" in d:
            line += f" | clean renders of the test shape {txt(over(d['clean_points'], d['clean_colours'], d['clean_poses']))}"
        report(line)
        if args.variants:
            report(f"RESULT variants {tag} | test {variants([d['test_points']], [d['test_colours']], [d['test_true']])} | clean "
                   f"{variants(d['clean_points'], d['clean_colours'], d['clean_poses'])} | train-fit "
                   f"{variants(clouds.points[::max(1, len(clouds) // 12)], clouds.colours[::max(1, len(clouds) // 12)], clouds.poses[::max(1, len(clouds) // 12)])}")

    def variants(pts_list, col_list, pose_list) -> str:
        """Mean z/x errors (deg) of other decodings of the same per-point outputs."""
        from scipy.spatial import cKDTree

        from tiebot.cloth.keypoint_frames import orthonormal_frame

        res: dict[str, list] = {}
        for pts, cols, poses in zip(pts_list, col_list, pose_list):
            kp, out = det.predict(pts, cols)
            q, prob, nz, nx = out["points"], out["prob"], out["normal"], out["direction"]
            tree, top = cKDTree(q), max(1, int(round(0.05 * len(q))))
            for k in range(prob.shape[1]):
                idx = np.argpartition(-prob[:, k], top - 1)[:top]
                p = kp.poses[k, :3, 3]
                cands = {}
                for r in (0.01, 0.02, 0.03):
                    near = np.asarray(tree.query_ball_point(p, r), dtype=np.int64)
                    near = near if len(near) else idx
                    cands[f"ball{r}"] = (nz[near].mean(0), nx[near].mean(0))
                for e in (1, 4, 16):
                    ww = prob[idx, k] ** e / (prob[idx, k] ** e).sum()
                    cands[f"top5%p^{e}"] = (ww @ nz[idx], ww @ nx[idx])
                nn = tree.query(p, 5)[1]
                cands["5nn"] = (nz[nn].mean(0), nx[nn].mean(0))
                for name, (zz, xx) in cands.items():
                    r = orthonormal_frame(zz, xx)
                    res.setdefault(name, []).append((angle(r[:, 2], poses[k, :3, 2]), angle(r[:, 0], poses[k, :3, 0])))
        return " ".join(f"{n} {np.mean([a for a, _ in v]):.1f}/{np.mean([b for _, b in v]):.1f}" for n, v in res.items())

    score(args.model or "warm-start")
    if args.steps == 0:
        return
    t0 = time.perf_counter()
    hist = train(net, clouds, tp, args.steps, int(d["seed"]), dev)
    det.net = net.eval()
    msg = (f"RESULT trained {args.steps} steps in {time.perf_counter() - t0:.1f} s on {dev}, loss {hist[-1]['total']:.4f} "
          f"(prob {hist[-1]['prob']:.4f} z {hist[-1]['z']:.3f} x {hist[-1]['x']:.3f})")
    report(msg)
    score(f"clouds {len(clouds)} steps {args.steps}{' fresh' if args.fresh else ''}")
    if args.save:
        from tiebot.nets.keypoint_train import save_checkpoint

        save_checkpoint(args.save, net.cpu(), net_params, {"prototype": "kp_budget fit", "steps": args.steps})


def oracle(args) -> None:
    """The decoding's floor: decode the *true* per-point labels of the training clouds (every 3rd)
    with the stage's 3 cm ball and sharper variants, against the true keypoint poses."""
    from scipy.spatial import cKDTree

    from tiebot.cloth.keypoint_frames import orthonormal_frame

    d = np.load(args.data)

    def angle(a, b):
        return np.degrees(np.arccos(np.clip((a * b).sum(-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1), -1, 1)))

    res: dict[str, list] = {}
    for j in range(0, len(d["points"]), 3):
        pts, prob, z, x, poses = (d[k][j].astype(np.float64) for k in ("points", "prob", "z", "x", "poses"))
        tree, top = cKDTree(pts), int(round(0.05 * len(pts)))
        for k in range(5):
            idx = np.argpartition(-prob[:, k], top - 1)[:top]
            w = prob[idx, k] / prob[idx, k].sum()
            p = w @ pts[idx]
            cands = {}
            for r in (0.01, 0.03):
                near = np.asarray(tree.query_ball_point(p, r), dtype=np.int64)
                near = near if len(near) else idx
                cands[f"ball {r} m"] = (z[near].mean(0), x[near].mean(0))
            for e in (1, 4, 16):
                ww = prob[idx, k] ** e / (prob[idx, k] ** e).sum()
                cands[f"top 5% weights p^{e}"] = (ww @ z[idx], ww @ x[idx])
            nn = tree.query(poses[k, :3, 3])[1]
            cands["label at the point nearest the true keypoint"] = (z[nn], x[nn])
            for name, (zz, xx) in cands.items():
                r = orthonormal_frame(zz, xx)
                res.setdefault(name, []).append((angle(r[:, 2], poses[k, :3, 2]), angle(r[:, 0], poses[k, :3, 0])))
    for name, v in res.items():
        v = np.array(v)
        print(f"RESULT oracle {name}: mean z {v[:, 0].mean():.1f} x {v[:, 1].mean():.1f} | median z {np.median(v[:, 0]):.1f} x {np.median(v[:, 1]):.1f}")


def main() -> None:
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("make")
    m.add_argument("frame", type=int)
    m.add_argument("--shapes", type=int, default=16)
    m.add_argument("--out", required=True)
    m.add_argument("--reuse", action="store_true", help="keep the training clouds already in --out")
    f = sub.add_parser("fit")
    f.add_argument("data")
    f.add_argument("--steps", type=int, default=150)
    f.add_argument("--device", default="cpu")
    f.add_argument("--lr", type=float)
    f.add_argument("--direction-weight", type=float)
    f.add_argument("--fresh", action="store_true")
    f.add_argument("--clouds", type=int, help="use the first N clouds only")
    f.add_argument("--net", help="JSON overrides of keypoints.net for --fresh")
    f.add_argument("--model", help="start from (and score) this checkpoint instead of the warm start")
    f.add_argument("--log", help="append the RESULT lines to this file")
    f.add_argument("--save", help="write the trained checkpoint here")
    f.add_argument("--variants", action="store_true", help="also score other decodings of the same outputs")
    o = sub.add_parser("oracle")
    o.add_argument("data")
    args = ap.parse_args()
    {"make": make, "fit": fit, "oracle": oracle}[args.cmd](args)


if __name__ == "__main__":
    main()
