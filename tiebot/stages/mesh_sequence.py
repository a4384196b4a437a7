"""Stage ``mesh_sequence``: HFM over one segment of a demonstration, for every method.

A demonstration is cut at its subgoal boundaries (the recording's phase starts) into
segments; DVC runs one stage per segment (``mesh_sequence@<case>-<k>``), each starting from
the previous segment's last mesh and retrained detector (segment 0: ``mesh_align``'s mesh
and the initial detector). The retrained checkpoints are therefore cached, versioned outputs
of the segment that made them, and a change to a later segment's parameters
(``mesh_sequence.segments.<case>-<k>``) reruns that segment and the ones after it only.

For each method of ``mesh_sequence.methods`` (``ours``, ``no_fm``, ``no_kp``, ``no_lf``:
:data:`tiebot.real2sim.hfm.METHODS`; ``cpd``: the baseline) writes
``<out>/<case>/<case>-<k>/<method>/``: ``frame_<t>.ply`` per frame, ``last.ply``,
``frames.csv`` (Chamfer distances, self-intersections, controls, keypoints used, retrains,
what the topology guard dropped, seconds, flag), ``detector.pt`` (the method's detector after this segment, keypoint methods)
and ``progress.json``. A killed run resumes from its last finished frame: the progress file
records the frames done and a hash of everything they depend on. ``ours`` also goes to
``ours.mcap`` (topic ``/tie/mesh``).
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import time
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from tiebot.cloth.sim import ClothSim
from tiebot.cloth.template import ClothTemplate, load_template
from tiebot.config import Config, HandConfig
from tiebot.io.atomic import write_text
from tiebot.io.mesh import MeshData, read_ply, write_ply
from tiebot.io.recording import Frame, RecordingError, RecordingWriter, read_recording
from tiebot.io.workers import process_pool
from tiebot.nets.keypoint_train import load_checkpoint, save_checkpoint
from tiebot.perception.hand import FrameHands
from tiebot.perception.keypoints import KeypointDetector, KeypointError
from tiebot.real2sim.hfm import METHODS, FrameInput, HFMParams, cpd_step, estimate, measure, surface_samples
from tiebot.render.camera import frame_camera

log = logging.getLogger(__name__)


def segment_frames(phases: list[int], n_frames: int, index: int, path: Path) -> range:
    """Frames of segment ``index``: from its phase start (frame 0 is the alignment's) to the next."""
    bounds = sorted(set(phases or [0])) + [n_frames]
    if not 0 <= index < len(bounds) - 1:
        raise RecordingError(f"{path}: segment {index} asked for, but the recording has {len(bounds) - 1} "
                             f"(phase starts {phases}); fix params mesh_sequence.segments")
    return range(max(1, bounds[index]), bounds[index + 1])


def hfm_params(cfg: Config, key: str) -> HFMParams:
    """The HFM settings of segment ``key``: ``mesh_sequence.hfm`` with the segment's overrides."""
    return cfg.mesh_sequence.segment_hfm(key)


def _digest(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def code_digest() -> str:
    """A hash of the source of the modules a fitted frame depends on (HFM, the simulator, the
    keypoint detector, its CPU kernels and its retraining, this stage): a resumed run must not keep frames that
    older code made (DVC reruns the stage after a code change, but the outputs persist)."""
    import inspect
    import sys

    from tiebot.cloth import keypoint_frames, sim, template, topology
    from tiebot.nets import cpu_kernels, keypoint_train, pointnet2
    from tiebot.perception import flow, hand, keypoints
    from tiebot.real2sim import hand_hold, hfm, keypoint_data, keypoint_retrain
    from tiebot.render import ground_truth  # hfm.visible_layer's ray casts

    mods = (hfm, hand_hold, sim, template, topology, keypoint_frames, keypoints, hand, flow, keypoint_retrain, keypoint_data,
            pointnet2, keypoint_train, cpu_kernels, ground_truth)
    h = hashlib.sha256()
    for m in (*mods, sys.modules[__name__]):
        h.update(Path(inspect.getfile(m)).read_bytes())
    return h.hexdigest()[:16]


def _load_mesh(path: Path, tpl: ClothTemplate) -> np.ndarray:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found (run the previous stage: `dvc repro`)")
    v = np.asarray(read_ply(path).vertices, np.float64)
    if v.shape != tpl.vertices.shape:
        raise ValueError(f"{path}: {len(v)} vertices, the template has {tpl.num_vertices}")
    return v


class _Detector:
    """A method's current detector, retrained near its own estimates (warm start)."""

    def __init__(self, cfg: Config, net, trainer_factory, seed: int, out: Path, keypoint_arc: np.ndarray | None = None):
        self.cfg, self.trainer_factory, self.seed, self.out = cfg, trainer_factory, seed, out
        self.detector = KeypointDetector(net, cfg.keypoints.net, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=keypoint_arc)
        self.events: list[dict] = []

    @property
    def net(self):
        return self.detector.net

    def detect(self, points, colours, hand_points=None):
        try:
            kp, _ = self.detector.predict(points, colours, hand=hand_points)
        except KeypointError:
            return None
        return kp.poses

    def retrain(self, mesh: np.ndarray) -> None:
        trainer = self.trainer_factory()
        net, rep = trainer.train_near(mesh, seed=self.seed + len(self.events), net=self.net)
        self.detector.net = net.eval()
        self.events.append(rep.provenance())  # no seconds: the checkpoint stays byte-identical run to run
        save_checkpoint(self.out / "detector.pt", self.net, self.cfg.keypoints.net, {"retrains": self.events})


def run_method(cfg: Config, key: str, method: str, tpl: ClothTemplate, frames: list[FrameInput], start: np.ndarray,
               start_detector: Path | None, out: Path, trainer_factory, depends: str, start_held: list[int] = ()) -> pd.DataFrame:
    """One method over the segment's frames, resuming where a killed run stopped."""
    params = hfm_params(cfg, key)
    progress_path = out / "progress.json"
    digest = _digest(depends, method, params.model_dump(), code_digest())
    done: list[dict] = []
    if progress_path.is_file():
        prog = json.loads(progress_path.read_text())
        if prog.get("digest") == digest:
            done = prog["rows"]
        else:
            log.info("%s: inputs changed since the last run, starting the segment again", out)
    if not done and out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    prev = start if not done else _load_mesh(out / f"frame_{done[-1]['frame']:04d}.ply", tpl)
    held = start_held if not done else done[-1].get("held", [])
    todo = [f for f in frames if f.index > (done[-1]["frame"] if done else -1)]
    detector = None
    if start_detector is not None:
        ckpt = out / "detector.pt" if (out / "detector.pt").is_file() else start_detector
        net, _, meta = load_checkpoint(ckpt)
        detector = _Detector(cfg, net, trainer_factory, cfg.seed + 1000 * (1 + sorted(cfg.mesh_sequence.segments).index(key)), out,
                             tpl.keypoint_arclength())
        detector.events = list(meta.get("retrains", [])) if ckpt == out / "detector.pt" else []
        if ckpt != out / "detector.pt":
            save_checkpoint(out / "detector.pt", net, cfg.keypoints.net, {"retrains": []})
    samples = surface_samples(tpl, 4000, seed=cfg.seed)
    if method == "cpd":
        c = cfg.mesh_sequence.cpd

        def results():
            p = prev
            for f in todo:
                t0 = time.perf_counter()
                p = cpd_step(np.asarray(f.points, np.float64), p, c.alpha, c.beta, c.iterations, cfg.seed + f.index, c.points)
                r = measure(tpl, f.index, p, np.asarray(f.points, np.float64), samples, t0, controls=tpl.num_vertices, keypoints_used=0)
                if r.chamfer > params.chamfer_threshold:
                    r.flag = f"Chamfer {r.chamfer:.4f} m above the threshold {params.chamfer_threshold} m"
                yield r
        stream = results()
    else:
        sim = ClothSim(tpl, cfg.tie_material, cfg.sim, device=cfg.device)  # params device: cpu | cuda | auto
        stream = estimate(sim, tpl, todo, prev, METHODS[method], params,
                          detect=detector.detect if detector else None,
                          retrain=detector.retrain if detector and method in cfg.mesh_sequence.retrain_methods else None,
                          samples=samples, retrains_done=len(detector.events) if detector else 0, held=held)
    rows = list(done)
    for r in tqdm(stream, total=len(todo), desc=f"{key} {method}", leave=False):
        write_ply(out / f"frame_{r.index:04d}.ply", MeshData(r.positions.astype(np.float64), tpl.faces, uv=tpl.uv))
        rows.append({"frame": r.index, "chamfer_m": round(r.chamfer, 6), "chamfer_mesh_to_cloud_m": round(r.chamfer_mesh_to_cloud, 6),
                     "intersections": r.intersections, "controls": r.controls, "keypoints_used": r.keypoints_used,
                     "retrained": r.retrained, "guard": r.extra.get("guard", ""), "cloud_controls": r.extra.get("cloud_controls", 0), "held": r.extra.get("held", []), "seconds": round(r.seconds, 3), "flag": r.flag})
        write_text(progress_path, json.dumps({"digest": digest, "rows": rows}) + "\n")
    # The hand's grasp is the loop's state: the next segment starts from it (like last.ply).
    write_text(out / "held.json", json.dumps(rows[-1].get("held", []) if rows else list(start_held)) + "\n")
    table = pd.DataFrame([{**r, "held": len(r.get("held", []))} for r in rows])  # frames.csv: how many vertices the hand holds
    write_text(out / "frames.csv", table.to_csv(index=False))
    last = out / f"frame_{rows[-1]['frame']:04d}.ply" if rows else None
    write_ply(out / "last.ply", MeshData(_load_mesh(last, tpl) if last else start, tpl.faces, uv=tpl.uv))
    return table


def _inputs(cfg: Config, key: str, segment_dir: Path, match_dir: Path, hands: bool = True,
            hand_params: HandConfig | None = None):
    """The segment's recording, span and :class:`FrameInput` list, checked. ``hands=False``
    leaves out the hand's motion (seconds a frame), for a caller that does not use it;
    ``hand_params`` replaces the segment's hand settings (a replay that tries others)."""
    spec = cfg.mesh_sequence.segments[key]
    seg_path, match_path = Path(segment_dir) / f"{spec.case}.mcap", Path(match_dir) / f"{spec.case}.mcap"
    for p in (seg_path, match_path):
        if not p.is_file():
            raise RecordingError(f"{p}: not found (run `dvc repro match`)")
    seg, mt = read_recording(seg_path), read_recording(match_path)
    if len(seg) != len(mt):
        raise RecordingError(f"{match_path}: {len(mt)} frames, {seg_path} has {len(seg)}")
    span = segment_frames(seg.phases, len(seg), spec.index, seg_path)
    frames = []
    seen = FrameHands(seg.calibration, seg.frames, hand_params or hfm_params(cfg, key).hand)
    for t in span:
        f = seg.frames[t]
        if f.points is None or f.point_colors is None:
            raise RecordingError(f"{seg_path}: topic '/tie/points', frame {t}: no segmented cloud")
        try:
            hand = seen.motion(t) if t > 0 and hands else None
            # The detector's hand input: frame t's own hand points, by the same rule.
            hand_points = seen.points(t) if cfg.keypoints.net.hand else None
        except ValueError as e:
            raise RecordingError(f"{seg_path}: {e}") from e
        # The matches start in frame t-1: its camera saw their points (hfm.visible_layer).
        eye = frame_camera(seg.calibration, seg.frames[t - 1]).pose[:3, 3] if t > 0 else None
        frames.append(FrameInput(t, f.points.astype(np.float64), f.point_colors.astype(np.float64) / 255.0, mt.frames[t].matches, hand,
                                 hand_points, eye))
    return seg, span, frames


def method_job(cfg: Config, key: str, method: str, segment_dir: Path, match_dir: Path, model_dir: Path, mesh_dir: Path) -> dict:
    """One method over segment ``key``, from the previous segment's outputs; its summary.
    (A top-level function: the methods of a segment run in parallel processes.)"""
    spec = cfg.mesh_sequence.segments[key]
    case, k = spec.case, spec.index
    seg, span, frames = _inputs(cfg, key, segment_dir, match_dir, hands=method != "cpd" and METHODS[method].use_hand)
    case_dir = Path(mesh_dir) / case
    tpl = load_template(case_dir / "align" / "template.ply")
    prev_dir = case_dir / "align" if k == 0 else case_dir / spec.prev
    trainer = None

    def trainer_factory():
        nonlocal trainer
        if trainer is None:
            from tiebot.real2sim.keypoint_retrain import KeypointTrainer
            from tiebot.stages.keypoints import recording_camera

            trainer = KeypointTrainer(cfg, tpl, recording_camera(seg))
        return trainer

    start = _load_mesh(prev_dir / ("initial.ply" if k == 0 else f"{method}/last.ply"), tpl)
    held_path = prev_dir / method / "held.json"
    start_held = json.loads(held_path.read_text()) if k > 0 and held_path.is_file() else []
    start_detector = None
    if method != "cpd" and METHODS[method].use_keypoints:
        start_detector = Path(model_dir) / "initial.pt" if k == 0 else prev_dir / method / "detector.pt"
        if not start_detector.is_file():
            raise FileNotFoundError(f"{start_detector}: not found (run `dvc repro keypoints` / the previous segment)")
    depends = [_digest(start.round(7).tolist()), _file_digest(start_detector), cfg.seed, cfg.sim.model_dump(),
               cfg.tie_material.model_dump(), cfg.keypoints.model_dump(), cfg.mesh_sequence.cpd.model_dump() if method == "cpd" else None,
               span.start, span.stop, start_held]
    try:
        table = run_method(cfg, key, method, tpl, frames, start, start_detector, case_dir / key / method, trainer_factory, _digest(depends),
                           start_held)
    finally:
        if trainer is not None:
            trainer.close()
    return {
        "chamfer_m_mean": round(float(table["chamfer_m"].mean()), 5) if len(table) else None,
        "flagged": int((table["flag"].fillna("") != "").sum()) if len(table) else 0,
        "retrains": int(table["retrained"].sum()) if len(table) else 0,
        "seconds_per_frame_median": round(float(table["seconds"].median()), 3) if len(table) else None,
        "seconds_total": round(float(table["seconds"].sum()), 1) if len(table) else 0.0,
    }


def _file_digest(path: Path | None) -> str | None:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16] if path is not None else None


def run(cfg: Config, key: str, segment_dir: Path = Path("data/segment"), match_dir: Path = Path("data/match"),
        model_dir: Path = Path("models/keypoints"), mesh_dir: Path = Path("data/mesh")) -> dict:
    """HFM (and the ablations and CPD) over segment ``key`` (``<case>-<k>``); returns a summary.

    The methods are independent and run in ``mesh_sequence.workers`` processes.
    """
    ms = cfg.mesh_sequence
    if key not in ms.segments:
        raise KeyError(f"segment {key!r} is not in params mesh_sequence.segments ({sorted(ms.segments)})")
    spec = ms.segments[key]
    seg, span, _ = _inputs(cfg, key, segment_dir, match_dir, hands=False)
    args = (segment_dir, match_dir, model_dir, mesh_dir)
    summary = {"case": spec.case, "segment": spec.index, "frames": [span.start, span.stop - 1], "methods": {}}
    if ms.workers > 1 and len(ms.methods) > 1:
        with process_pool(ms.workers) as pool:
            jobs = {m: pool.submit(method_job, cfg, key, m, *args) for m in ms.methods}
            summary["methods"] = {m: j.result() for m, j in jobs.items()}
    else:
        summary["methods"] = {m: method_job(cfg, key, m, *args) for m in ms.methods}
    case_dir = Path(mesh_dir) / spec.case
    if "ours" in ms.methods:
        tpl = load_template(case_dir / "align" / "template.ply")
        with RecordingWriter(case_dir / key / "ours.mcap", seg.calibration, metadata=dict(seg.metadata)) as w:
            for t in span:
                f = seg.frames[t]
                mesh = _load_mesh(case_dir / key / "ours" / f"frame_{t:04d}.ply", tpl)
                w.write(Frame(index=t, t_ns=f.t_ns, color=f.color, depth=f.depth, camera_pose=f.camera_pose, mesh=(mesh, tpl.faces)))
    write_text(case_dir / key / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary
