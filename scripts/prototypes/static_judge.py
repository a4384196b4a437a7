"""PROTOTYPE (a diagnostic, not used by the pipeline): would a detector retrained near Y_24 tell
the right frame-25 fit of fold-0, where `hfm.static_matches` fits the frame with and without its
still matches?

Takes two `mesh_sequence` output folders of one draw (e.g. from `stage_draws.py fold-0 --seeds S
--base-set mesh_sequence.hfm.static_matches=null`: base = with matches, variant = without) and
the draw's seed. Retrains the draw's detector near their shared Y_24 (the pipeline's
`train_near`, warm start), detects on frame 25's cloud and prints, for each fit, its error and
how far its five key vertices lie from the detections (mean and median).

    python scripts/prototypes/static_judge.py s3 /tmp/sdf/base-s3/out /tmp/sdf/variant-s3/out 3

Measured 2026-12-25 (session 47, seeds 1-5): the median picks the better fit in 5 of 5, the mean
in 4 of 5; but the same judge inside `estimate`, with the stage's own retrain seeds, picked right
in 2 of 5, no better than the Chamfer rule: one retrain draw decides (docs/real2sim.md, "The
settled fold").
"""
import sys
from pathlib import Path
import numpy as np
sys.path.insert(0, str(Path(__file__).parent))

def main():
    from replay_segment import segment_start
    from tiebot.eval.mesh_error import vertex_error
    from tiebot.io.mesh import read_ply
    from tiebot.nets.keypoint_train import load_checkpoint
    from tiebot.perception.keypoints import KeypointDetector
    from tiebot.real2sim.keypoint_retrain import KeypointTrainer
    from tiebot.stages.keypoints import recording_camera
    from tiebot.eval.keypoints import true_keypoint_poses
    name, with_m, without_m, seed = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]), int(sys.argv[4])
    st = segment_start("fold-0", "ours")
    cfg, tpl, truth, ttpl, seg, frames = (st[k] for k in ("cfg", "tpl", "truth", "ttpl", "seg", "frames"))
    d = lambda r, t: np.asarray(read_ply(r / "fold" / "fold-0" / "ours" / f"frame_{t:04d}.ply").vertices, np.float64)
    y24 = d(with_m, 24)
    assert np.allclose(y24, d(without_m, 24))
    ckpt = with_m / "fold" / "fold-0" / "ours" / "detector.pt"
    net, _, _ = load_checkpoint(ckpt if ckpt.is_file() else st["detector"])
    with KeypointTrainer(cfg, tpl, recording_camera(seg)) as tr:
        new, rep = tr.train_near(y24, seed=cfg.seed + 7000 + seed, net=net)
    det = KeypointDetector(new.eval(), cfg.keypoints.net, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=tpl.keypoint_arclength())
    f = next(x for x in frames if x.index == 25)
    kp, _ = det.predict(f.points, f.colours)
    pos = kp.poses[:, :3, 3]
    gt = truth.frames[25].mesh_gt[0]
    true = true_keypoint_poses(ttpl, gt, tpl.uv[tpl.keypoints])[:, :3, 3]
    print(f"{name}: detection error per keypoint (m) {np.round(np.linalg.norm(pos - true, axis=1), 3)}")
    for label, r in (("with matches", with_m), ("without", without_m)):
        y = d(r, 25)
        kd = np.linalg.norm(y[tpl.keypoints] - pos, axis=1)
        print(f"RESULT {name} {label}: error {vertex_error(y, tpl, gt, ttpl):.4f} key vertices to detections {np.round(kd, 3)} mean {kd.mean():.4f} median {np.median(kd):.4f}")

if __name__ == "__main__":
    main()
