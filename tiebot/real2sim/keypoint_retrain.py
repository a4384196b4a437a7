"""Training the keypoint detector near a shape (iterative), or on random shapes (RS baseline).

TieBot's Real2Sim retrains the detector whenever its estimate drifts: shapes are generated near
the current mesh, and the detector is fine-tuned on them from its last weights
(:meth:`KeypointTrainer.train_near`). The random-sample baseline of the paper's Table 3 trains
one model on many random shapes of the initial tie (:meth:`KeypointTrainer.train_random`).
"""

from __future__ import annotations

import copy
import logging
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm import tqdm

from tiebot.cloth.template import ClothTemplate
from tiebot.config import Config
from tiebot.nets.keypoint_train import net_config, resolve_device, train
from tiebot.nets.pointnet2 import KeypointNet
from tiebot.perception.keypoints import KeypointDetector
from tiebot.real2sim.keypoint_data import CloudSet, ShapeMaker, render_clouds
from tiebot.render.camera import PinholeCamera

log = logging.getLogger(__name__)


@dataclass
class TrainReport:
    """What a (re)training cost and how it ended: seconds of simulation, rendering and training."""

    shapes: int
    clouds: int
    steps: int
    sim_s: float
    render_s: float
    train_s: float
    final_loss: float
    history: list[dict[str, float]] = field(default_factory=list, repr=False)

    @property
    def total_s(self) -> float:
        return self.sim_s + self.render_s + self.train_s

    def summary(self) -> dict:
        return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in vars(self).items() if k != "history"} | {
            "total_s": round(self.total_s, 2)
        }

    def provenance(self) -> dict:
        """:meth:`summary` without the seconds: what a checkpoint keeps, so that the same
        training gives a byte-identical file (timings go to the metrics files)."""
        return {k: v for k, v in self.summary().items() if not k.endswith("_s")}


class KeypointTrainer:
    """Makes training clouds in simulation and trains detectors; holds the simulator workers.

    Args:
        cfg: the whole configuration (``keypoints``, ``sim``, ``tie_material``, ``render``).
        template: the estimator's tie.
        camera: the recording's camera (intrinsics and pose); training clouds are rendered
            from jittered copies of it.
    """

    def __init__(self, cfg: Config, template: ClothTemplate, camera: PinholeCamera):
        self.cfg, self.template, self.camera = cfg, template, camera
        self.kp = cfg.keypoints
        self.device = resolve_device(self.kp.device)
        sim_device = "cuda" if self.device.type == "cuda" else "cpu"
        self.shapes = ShapeMaker(template, cfg.tie_material, cfg.sim, self.kp.data, device=sim_device)

    def close(self) -> None:
        self.shapes.close()

    def __enter__(self) -> KeypointTrainer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def new_net(self, seed: int) -> KeypointNet:
        torch.manual_seed(seed)
        return KeypointNet(net_config(self.kp.net)).to(self.device)

    def detector(self, net: KeypointNet) -> KeypointDetector:
        return KeypointDetector(net, self.kp.net, self.kp.decode, self.device, seed=self.cfg.seed,
                                keypoint_arc=self.template.keypoint_arclength())

    def clouds_near(self, mesh: np.ndarray, count: int, seed: int, rounds: int = 1, scale: float = 1.0) -> tuple[CloudSet, float, float]:
        """Labelled clouds of ``count`` shapes simulated near ``mesh`` (V, 3); and the seconds of
        simulation and of rendering."""
        t0 = time.perf_counter()
        shapes = self.shapes.make(mesh, count, seed, rounds, scale)
        t1 = time.perf_counter()
        with tqdm(total=count, desc="render training clouds", leave=False) as bar:
            clouds = render_clouds(self.template, shapes, self.camera, self.kp.data, self.kp.net.points, self.cfg.render, seed, bar,
                                   hand=self.cfg.mesh_sequence.hfm.hand if self.kp.net.hand else None,
                                   hand_points=self.kp.net.hand_points)
        return clouds, t1 - t0, time.perf_counter() - t1

    def _fit(self, net: KeypointNet, clouds: CloudSet, steps: int, seed: int, desc: str, sim_s: float, render_s: float, shapes: int):
        t0 = time.perf_counter()
        history = train(net, clouds, self.kp.train, steps, seed, self.device, desc)
        rep = TrainReport(shapes, len(clouds), steps, sim_s, render_s, time.perf_counter() - t0, history[-1]["total"], history)
        log.info("%s: %s", desc, rep.summary())  # as it ends: a run stopped later still tells what each training cost
        return net, rep

    def train_near(self, mesh: np.ndarray, seed: int, net: KeypointNet | None = None, steps: int | None = None,
                   count: int | None = None) -> tuple[KeypointNet, TrainReport]:
        """Fine-tune on shapes simulated near ``mesh`` (V, 3) m, the current estimate.

        Args:
            net: warm start; a copy is trained, ``net`` is left as it is. ``None``: a fresh net
                (then ``keypoints.train.steps``, else ``retrain_steps``, unless ``steps``).
            count: shapes to simulate (default ``keypoints.data.shapes``).
        """
        warm = net is not None
        net = copy.deepcopy(net) if warm else self.new_net(seed)
        steps = steps or (self.kp.train.retrain_steps if warm else self.kp.train.steps)
        count = count or self.kp.data.shapes
        clouds, sim_s, render_s = self.clouds_near(mesh, count, seed)
        return self._fit(net, clouds, steps, seed, "retrain keypoints" if warm else "train keypoints", sim_s, render_s, count)

    def train_random(self, rest: np.ndarray, seed: int, steps: int, net: KeypointNet | None = None) -> tuple[KeypointNet, TrainReport]:
        """The random-sample (RS) baseline: one model on ``keypoints.data.rs_shapes`` random
        shapes of the initial tie ``rest``, each ``rs_rounds`` successive random moves
        ``rs_scale`` times as large as near-shape moves.

        Args:
            net: warm start (a copy is trained), e.g. the initial detector; ``None``: a fresh net.
        """
        d = self.kp.data
        clouds, sim_s, render_s = self.clouds_near(rest, d.rs_shapes, seed, rounds=d.rs_rounds, scale=d.rs_scale)
        net = copy.deepcopy(net) if net is not None else self.new_net(seed)
        return self._fit(net, clouds, steps, seed, "train RS keypoints", sim_s, render_s, d.rs_shapes)
