"""PROTOTYPE (not used by the pipeline): the keypoint axes from the *vote* head against the
per-point axes, decoded from the same checkpoints and test clouds as Table 3.

The per-point heads (the paper's) predict each point's own normal and midline direction, and
decoding averages them over the keypoint's top points; where the cloth turns under those points
(a knot) the average is off even when every prediction is right (docs/keypoints.md, "What
limits it"). The vote head (``keypoints.net.votes``, the default since afedc38) makes every
point predict the z and x axes *of keypoint k* (5 x 6 channels; L1, weighted by the point's
label probability for k), and ``decode.axes: vote`` averages those votes over the same top
points. Both heads sit on one trunk, so one training gives both decodings: positions are
identical, only the axes differ. This script decodes Table 3's checkpoints all three ways
(votes p^16, votes p^1, per-point p^16), e.g. after ``dvc repro keypoint_table``:

    .venv/bin/python scripts/prototypes/vote_axes.py --models models/keypoints

or for another retrain seed, in a params copy with ``seed: 1`` and models folder holding a copy
of ``initial.pt`` (the decoding is paired, so a seed is a second draw of the comparison):

    .venv/bin/tiebot keypoint_table --params /tmp/p1.yaml --templates data/templates \
        --input data/segment --truth data/demo --models /tmp/kv1/models --reports /tmp/kv1/reports
    .venv/bin/python scripts/prototypes/vote_axes.py --params /tmp/p1.yaml --models /tmp/kv1/models

Measured results: docs/keypoints.md, "Axes by votes".
"""
import argparse
from pathlib import Path

import pandas as pd

from decode_modes import table3_test_set  # this folder is first on sys.path when run as a script
from tiebot.config import load
from tiebot.eval.keypoints import pose_errors
from tiebot.nets.keypoint_train import load_checkpoint
from tiebot.perception.keypoints import KeypointDetector, decode
from tiebot.stages.keypoint_table import visible_keypoints
from proto_common import tie_arc  # noqa: E402 (this folder is first on sys.path when run as a script)


DECODES = (("vote", 16.0), ("vote", 1.0), ("top", 16.0))

ap = argparse.ArgumentParser()
ap.add_argument("--params", default="params.yaml")
ap.add_argument("--models", type=Path, default=Path("models/keypoints"))
a = ap.parse_args()
cfg = load(a.params)
rows = []
for t, cloud, true in table3_test_set(cfg):
    seen = visible_keypoints(cloud[0], true)
    for method, path in (("Iterative", a.models / "table3" / f"iterative_{t:04d}.pt"), ("RS", a.models / "table3" / "rs.pt"), ("Initial", a.models / "initial.pt")):
        if not path.is_file():
            print(f"skipping {method} at frame {t}: no {path}")
            continue
        net, _, _ = load_checkpoint(path)
        _, out = KeypointDetector(net, cfg.keypoints.net, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=tie_arc()).predict(*cloud)  # one forward pass
        for axes, power in DECODES:
            dec = cfg.keypoints.decode.model_copy(update={"axes": axes, "axis_power": power})
            kp = decode(out["points"], out["prob"], out["normal"], out["direction"], dec, (out["vote_z"], out["vote_x"]))
            e = pose_errors(kp.poses, true)
            rows += [dict(method=method, decode=f"{axes}{power:g}", frame=t, keypoint=k, visible=bool(seen[k]), **{m: float(x[k]) for m, x in e.items()}) for k in range(len(true))]
df = pd.DataFrame(rows)
pd.set_option("display.width", 200)
print(df.groupby(["method", "decode"])[["position", "z", "x"]].mean().round(4))
print("in view only")
print(df[df.visible].groupby(["method", "decode"])[["position", "z", "x"]].mean().round(4))
print(df[df.method == "Iterative"].pivot_table(index=["frame", "keypoint"], columns="decode", values=["z", "x"]).round(1))
df.to_csv(a.models / "vote_axes.csv", index=False)
