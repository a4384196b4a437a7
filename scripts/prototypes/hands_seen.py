"""PROTOTYPE, not used by the pipeline: does rendering the hands that
frame t-1 sees into the training clouds close Table 3's frame-58 gap?

Why: frame 58's Iterative detector finds every keypoint of the true frame-58 shape rendered
*without* hands within 3.7 cm (mean 0.014 m, four views), but misses them by 0.068 m on the
demo's cloud, where two hands cover the knot (docs/keypoints.md). The training clouds draw a
hand only at the random controls (1-2 random keypoints, held in half the shapes and drawn in
half of those), rarely where the demonstrator's hands are.

What it does: the hand points of frame t-1 (:func:`tiebot.perception.hand.hand_motion`, what
HFM already observes), clustered in x-y (5 cm single linkage), each cluster one hand occluder
at its lowest points; those hands are added to a share of the training renders near t-1's
true shape (the pipeline's seed for that frame), the previous Iterative checkpoint is retrained
(150 steps) and frame t is scored beside the pipeline's checkpoint.

    python scripts/prototypes/hands_seen.py 58 0.5     # frame, share of views with the hands

Measured 2026-12-17 (alone, this 2-core box, ~5 min; `58 0.5`): frame 58 position mean
0.0675 m (pipeline) -> 0.0719 m, z 19.4 -> 18.4 deg, x 19.5 -> 14.7 deg; keypoint 4 0.134 ->
0.141 m. Not adopted (docs/keypoints.md).
"""
import sys
from pathlib import Path
sys.path.insert(0, str(Path(__file__).parent))
import numpy as np, torch
from scipy.cluster.hierarchy import fclusterdata
from decode_modes import table3_test_set
from proto_common import tie_arc  # noqa: E402 (this folder is first on sys.path when run as a script)


def main():
    from tiebot.config import load
    from tiebot.cloth.template import load_template
    from tiebot.eval.truth import demo_template, true_shape
    from tiebot.eval.keypoints import pose_errors
    from tiebot.io.recording import read_recording
    from tiebot.nets.keypoint_train import load_checkpoint, train
    from tiebot.perception.hand import hand_motion
    from tiebot.perception.keypoints import KeypointDetector
    from tiebot.real2sim.keypoint_data import ShapeMaker, render_clouds
    import tiebot.render.rgbd as rgbd
    from tiebot.stages.keypoints import recording_camera
    T = int(sys.argv[1]); share = float(sys.argv[2])
    cfg = load("params.yaml")
    tpl = load_template(Path("data/templates/tie.ply"))
    truth, seg = read_recording("data/demo/knot.mcap"), read_recording("data/segment/knot.mcap")
    ttpl = demo_template(cfg, truth)
    hm = hand_motion(seg.calibration, seg.frames[T - 1], seg.frames[T], cfg.mesh_sequence.hfm.hand)
    pts = hm.start
    lab = fclusterdata(pts[:, :2], 0.05, criterion='distance', method='single') if len(pts) > 1 else np.zeros(len(pts), int)
    lab = np.where(np.bincount(lab)[lab] >= 5, lab, -1)
    occ = []
    for l in sorted(set(lab) - {-1}):
        q = pts[lab == l]
        low = q[q[:, 2] < q[:, 2].min() + 0.02]
        occ.append(rgbd.Occluder((float(np.median(low[:, 0])), float(np.median(low[:, 1])), float(max(q[:, 2].min() - 0.015, 0.0))), "hand", 0.0))
    print("hands seen at", T - 1, [tuple(round(c, 3) for c in o.position) for o in occ], "from", len(pts), "points")
    orig = rgbd.Renderer.render
    rng = np.random.default_rng(7)
    def render(self, cam, drawn, hands=(), *a, **k):
        extra = list(occ) if rng.random() < share else []
        return orig(self, cam, drawn, list(hands) + extra, *a, **k)
    rgbd.Renderer.render = render
    mesh = true_shape(ttpl, truth, T - 1, tpl)
    seed = cfg.seed + 1 + {20: 0, 39: 1, 58: 2, 78: 3}[T]
    with ShapeMaker(tpl, cfg.tie_material, cfg.sim, cfg.keypoints.data) as sm:
        shapes = sm.make(mesh, cfg.keypoints.data.shapes, seed)
    clouds = render_clouds(tpl, shapes, recording_camera(truth), cfg.keypoints.data, cfg.keypoints.net.points, cfg.render, seed)
    prev = {20: "models/keypoints/initial.pt", 39: "models/keypoints/table3/iterative_0020.pt", 58: "models/keypoints/table3/iterative_0039.pt", 78: "models/keypoints/table3/iterative_0058.pt"}[T]
    net, _, _ = load_checkpoint(Path(prev))
    train(net, clouds, cfg.keypoints.train, cfg.keypoints.train.retrain_steps, seed, torch.device("cpu"), "retrain")
    base, _, _ = load_checkpoint(Path(f"models/keypoints/table3/iterative_{T:04d}.pt"))
    for t, (cloud, col), true in table3_test_set(cfg):
        if t == T:
            for name, n in (("pipeline", base), (f"hands seen at t-1, share {share}", net)):
                kp, _ = KeypointDetector(n, cfg.keypoints.net, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=tie_arc()).predict(cloud, col)
                e = pose_errors(kp.poses, true)
                print(f"RESULT frame {T} {name}: pos {e['position'].round(3)} mean {e['position'].mean():.4f} | z {e['z'].round(1)} mean {e['z'].mean():.1f} | x {e['x'].round(1)} mean {e['x'].mean():.1f}")
if __name__ == "__main__":
    main()
