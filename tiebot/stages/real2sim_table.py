"""Stage ``real2sim_table``: the paper's Table 2 from the mesh sequences, and its figures.

For each case and method, the estimated meshes of all its segments (``data/mesh/<case>/``)
are compared with the demo's true meshes: mean per-vertex L2 distance, matched by UV
(:func:`tiebot.eval.mesh_error.vertex_error`), and whether the midline's Gauss code equals the
truth's. Writes ``<reports>/table2/`` (``table2.md``, ``table2.csv``, ``frames.csv``,
``curves.png``: error per frame and method, ``contact.png``: a contact sheet like the paper's
Fig. 8, ``<case>_overlay.png``: the estimate over the RGB frames, front and back in two
colours) and ``<reports>/metrics/mesh_sequence.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from tiebot.cloth.template import ClothTemplate, load_template
from tiebot.config import Config
from tiebot.eval.mesh_error import same_crossings, vertex_error
from tiebot.eval.truth import demo_template
from tiebot.io.atomic import write_text
from tiebot.io.mesh import read_ply
from tiebot.io.recording import RecordingError, read_recording
from tiebot.render.views import closeups, contact_sheet, write_png

CASES = ("flip", "ring_lift", "fold", "knot")
PAPER_ROW = {"flip": "exp1", "ring_lift": "exp2", "fold": "exp3"}
PAPER = {  # paper Table 2, L2 distance in its simulator's units
    "exp1": {"ours": 0.0248, "no_fm": 0.0732, "no_kp": 0.2424, "no_lf": 0.0512, "cpd": 0.1384},
    "exp2": {"ours": 0.0053, "no_fm": 0.0107, "no_kp": 0.0123, "no_lf": 0.0088, "cpd": 0.0661},
    "exp3": {"ours": 0.0032, "no_fm": 0.0093, "no_kp": 0.0053, "no_lf": 0.0049, "cpd": 0.1049},
}
LABELS = {"ours": "Ours", "no_fm": "w/o FM", "no_kp": "w/o KP", "no_lf": "w/o LF", "cpd": "CPD"}


def case_segments(cfg: Config, case: str) -> list[str]:
    return sorted((k for k, s in cfg.mesh_sequence.segments.items() if s.case == case), key=lambda k: cfg.mesh_sequence.segments[k].index)


def load_sequence(case_dir: Path, segments: list[str], method: str) -> dict[int, np.ndarray]:
    """Frame index -> estimated vertices (V, 3), frame 0 from the alignment."""
    out = {0: np.asarray(read_ply(case_dir / "align" / "initial.ply").vertices, np.float64)}
    for key in segments:
        folder = case_dir / key / method
        if not (folder / "frames.csv").is_file():
            raise FileNotFoundError(f"{folder}/frames.csv: not found (run `dvc repro mesh_sequence@{key}`)")
        for t in pd.read_csv(folder / "frames.csv")["frame"]:
            out[int(t)] = np.asarray(read_ply(folder / f"frame_{int(t):04d}.ply").vertices, np.float64)
    return out


def frame_errors(case: str, method: str, tpl: ClothTemplate, seq: dict[int, np.ndarray], truth, truth_tpl: ClothTemplate) -> list[dict]:
    """Table 2's rows for one method's sequence (frame -> vertices on ``tpl``): per frame the
    mean per-vertex error (m, by UV) and whether the midline's Gauss code equals the truth's
    (None for a template that is not a tie)."""
    rows = []
    for t, pos in sorted(seq.items()):
        gt = truth.frames[t].mesh_gt[0]
        rows.append({"case": case, "method": method, "frame": t, "error_m": vertex_error(pos, tpl, gt, truth_tpl),
                     "gauss_ok": same_crossings(pos, tpl, gt, truth_tpl) if tpl.name == "tie" else None})
    return rows


def _overlay(frame, cam, renderer, tpl: ClothTemplate, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The RGB frame with the estimated mesh drawn over it (front and back in the render
    colours), and the pixels (N, 2) (u, v) of the mesh and of the frame's tie."""
    from tiebot.render.rgbd import ClothMesh

    aspect = float(np.ptp(tpl.vertices[:, 0]) / max(np.ptp(tpl.vertices[:, 1]), 1e-9))
    view = renderer.render(cam, [ClothMesh(positions, tpl.faces, tpl.uv, aspect)])
    img = frame.color.astype(np.float32).copy()
    m = view.cloth_mask
    img[m] = 0.35 * img[m] + 0.65 * view.color[m]
    masks = [m] + ([frame.mask] if frame.mask is not None else [])
    rows, cols = np.nonzero(np.logical_or.reduce(masks))
    return img.astype(np.uint8), np.c_[cols, rows]


def real_tie1(cfg: Config, folder: Path, model_dir: Path, out: Path) -> dict:
    """The alignment and the w/o-FM fit on the real tie1 clouds: ``real_tie1.{csv,png}``; the means."""
    from tiebot.cloth.template import make_tie
    from tiebot.eval.real_mesh import fit_tie1
    from tiebot.eval.real_tie1 import real_views
    from tiebot.eval.real_keypoints import NO_HAND
    from tiebot.nets.keypoint_train import load_checkpoint
    from tiebot.perception.keypoints import KeypointDetector, KeypointError
    from tiebot.render.camera import PinholeCamera
    from tiebot.stages.mesh_align import settler

    net, params, _ = load_checkpoint(Path(model_dir) / "initial.pt")
    tie = make_tie(cfg.template.tie)
    det = KeypointDetector(net, params, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=tie.keypoint_arclength())

    def detect(points, colours):
        try:
            return det.predict(points, colours, hand=NO_HAND)[0].poses
        except KeypointError:
            return None

    fit = fit_tie1(cfg, folder, tie, detect, settler(cfg, cfg.mesh_sequence.align.settle_steps))
    write_text(out / "real_tie1.csv", fit.table.to_csv(index=False, float_format="%.6g"))
    from tiebot.render.rgbd import Renderer

    cam = PinholeCamera.from_config(cfg.camera)
    tiles = []
    with Renderer(cfg.render, seed=cfg.seed) as renderer:
        for (n, frame, mask, _), (_, r) in zip(real_views(cfg, folder), fit.table.iterrows()):
            frame.mask = mask
            img, pix = _overlay(frame, cam, renderer, fit.template, fit.meshes[n])
            tiles.append((img, pix, f"tie1 {n}: {100 * r.to_authors_surface_m:.1f} cm to the authors' mesh"))
    write_png(out / "real_tie1.png", contact_sheet(closeups(tiles), 4))
    t = fit.table
    return {"length_scale": round(fit.length_scale, 4), "width_scale": round(fit.width_scale, 4),
            "alignment": {k: round(float(t.iloc[0][k]), 5) for k in ("chamfer_m", "to_authors_surface_m", "keypoint_m")},
            "wo_fm_steps_mean": {k: round(float(t.iloc[1:][k].mean()), 5) for k in ("chamfer_m", "to_authors_surface_m", "keypoint_m")}}


def run(cfg: Config, demo_dir: Path = Path("data/demo"), segment_dir: Path = Path("data/segment"),
        mesh_dir: Path = Path("data/mesh"), report_dir: Path = Path("reports"), model_dir: Path = Path("models/keypoints")) -> dict:
    """Table 2 over ``CASES`` and ``mesh_sequence.methods``; returns the metrics."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tiebot.render.camera import frame_camera
    from tiebot.render.rgbd import Renderer

    methods = list(cfg.mesh_sequence.methods)
    out = Path(report_dir) / "table2"
    rows, per_case_frames = [], {}
    overlays, sheet = {}, []
    for case in CASES:
        segments = case_segments(cfg, case)
        if not segments:
            continue
        truth_path = Path(demo_dir) / f"{case}.mcap"
        if not truth_path.is_file():
            raise RecordingError(f"{truth_path}: not found (run `dvc repro demo`)")
        truth = read_recording(truth_path)
        ttpl = demo_template(cfg, truth)
        case_dir = Path(mesh_dir) / case
        tpl = load_template(case_dir / "align" / "template.ply")
        seqs = {m: load_sequence(case_dir, segments, m) for m in methods}
        for m, seq in seqs.items():
            rows += frame_errors(case, m, tpl, seq, truth, ttpl)
        per_case_frames[case] = (tpl, seqs, truth)
    frames = pd.DataFrame(rows)
    table = frames.groupby(["case", "method"]).agg(error_m=("error_m", "mean"), gauss_share=("gauss_ok", "mean")).reset_index()
    err = table.pivot(index="case", columns="method", values="error_m").reindex(index=[c for c in CASES if c in per_case_frames], columns=methods)
    gauss = table.pivot(index="case", columns="method", values="gauss_share").reindex(index=err.index, columns=methods)
    write_text(out / "frames.csv", frames.to_csv(index=False, float_format="%.6g"))
    write_text(out / "table2.csv", table.to_csv(index=False, float_format="%.6g"))
    lines = ["# Table 2: HFM, its ablations and CPD (mean per-vertex L2 distance to the truth, m, matched by UV)", "",
             "Generated by `dvc repro real2sim_table`. Frame 0 (the automatic alignment) included. In brackets: the share of "
             "frames whose midline Gauss code equals the truth's. Paper: its Table 2, in its simulator's units "
             "(not metres: its real tie1 data measures 0.2469 m per unit), so compare ratios, not values. "
             "Ours and the three ablations also pull toward cloud points the mesh does not explain and keep "
             "their topology (not in the paper; docs/real2sim.md).", "",
             "| case | " + " | ".join(LABELS[m] for m in methods) + " | paper (" + " / ".join(LABELS[m] for m in methods) + ") |",
             "|---|" + "---|" * (len(methods) + 1)]
    for case in err.index:
        paper = PAPER.get(PAPER_ROW.get(case, ""), {})
        cells = [f"{err.loc[case, m]:.4f} ({100 * gauss.loc[case, m]:.0f} %)" for m in methods]
        lines.append(f"| {case} | " + " | ".join(cells) + " | " + (" / ".join(str(paper.get(m, '–')) for m in methods) if paper else "–") + " |")
    write_text(out / "table2.md", "\n".join(lines) + "\n")
    # Per-frame error curves.
    fig, axes = plt.subplots(1, len(err.index), figsize=(4.2 * len(err.index), 3.2), squeeze=False)
    for ax, case in zip(axes[0], err.index):
        for m in methods:
            d = frames[(frames.case == case) & (frames.method == m)]
            ax.plot(d.frame, 100 * d.error_m, label=LABELS[m])
        ax.set_title(case)
        ax.set_xlabel("frame")
        ax.set_ylabel("per-vertex error (cm)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "curves.tmp.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(out / "curves.png")
    # Overlays (Ours over the RGB frames) and a Fig. 8-like contact sheet (last frame, every method).
    with Renderer(cfg.render, seed=cfg.seed) as renderer:
        for case in err.index:
            tpl, seqs, truth = per_case_frames[case]
            seg = read_recording(Path(segment_dir) / f"{case}.mcap")
            ts = sorted(seqs["ours"] if "ours" in seqs else seqs[methods[0]])
            pick = sorted({ts[int(round(i))] for i in np.linspace(0, len(ts) - 1, min(6, len(ts)))})
            m0 = "ours" if "ours" in seqs else methods[0]
            tiles = []
            for t in pick:
                f = seg.frames[t]
                img, pix = _overlay(f, frame_camera(seg.calibration, f), renderer, tpl, seqs[m0][t])
                e = frames[(frames.case == case) & (frames.method == m0) & (frames.frame == t)].error_m.iloc[0]
                tiles.append((img, pix, f"{case} {t} ({LABELS[m0]}): {100 * e:.1f} cm"))
            write_png(out / f"{case}_overlay.png", contact_sheet(closeups(tiles), 2))
            f = seg.frames[ts[-1]]
            cam = frame_camera(seg.calibration, f)
            row = [(f.color, np.zeros((0, 2)), f"{case} {ts[-1]}: input")]
            for m in methods:
                e = frames[(frames.case == case) & (frames.method == m) & (frames.frame == ts[-1])].error_m.iloc[0]
                img, pix = _overlay(f, cam, renderer, tpl, seqs[m][ts[-1]])
                row.append((img, pix, f"{LABELS[m]}: {100 * e:.1f} cm"))
            sheet += closeups(row)
    write_png(out / "contact.png", contact_sheet(sheet, len(methods) + 1) if len({t.shape for t in sheet}) == 1
              else np.vstack([contact_sheet(sheet[i:i + len(methods) + 1], len(methods) + 1) for i in range(0, len(sheet), len(methods) + 1)]))
    metrics = {case: {m: {"error_m": round(float(err.loc[case, m]), 5), "gauss_share": round(float(gauss.loc[case, m]), 4)}
                      for m in methods} for case in err.index}
    if cfg.mesh_sequence.real:
        metrics["real_tie1"] = real_tie1(cfg, Path(cfg.mesh_sequence.real), Path(model_dir), out)
    write_text(Path(report_dir) / "metrics" / "mesh_sequence.json", json.dumps(metrics, indent=2) + "\n")
    return metrics
