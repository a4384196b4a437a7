"""Ground truth of a synthetic demo recording: its own cloth, and shapes carried to the template."""

from __future__ import annotations

import numpy as np

from tiebot.cloth.material import transfer
from tiebot.cloth.template import ClothTemplate, make_tie, make_towel
from tiebot.config import Config
from tiebot.io.recording import Recording, RecordingError


def demo_template(cfg: Config, truth: Recording) -> ClothTemplate:
    """The demo's own cloth (the topology of its ``/tie/mesh_gt``), checked against the recording.

    Raises:
        RecordingError: the recording has no true mesh, or one of another size than
            params ``demo.<cloth>`` makes.
    """
    cloth = truth.metadata.get("tiebot", {}).get("cloth", "tie")
    tpl = make_tie(cfg.demo.tie) if cloth == "tie" else make_towel(cfg.demo.towel)
    n = len(truth.frames[0].mesh_gt[0]) if truth.frames and truth.frames[0].mesh_gt is not None else -1
    if tpl.num_vertices != n:
        raise RecordingError(
            f"{truth.path}: topic '/tie/mesh_gt' has {n} vertices but params demo.{cloth} makes {tpl.num_vertices}; "
            "the recording was made with other demo parameters (run `dvc repro demo`)"
        )
    return tpl


def true_shape(truth_tpl: ClothTemplate, truth: Recording, frame: int, tpl: ClothTemplate) -> np.ndarray:
    """The true mesh of ``frame`` carried over to the estimator's template ``tpl`` (V, 3), by UV."""
    return transfer(truth_tpl.uv, truth_tpl.faces, truth.frames[frame].mesh_gt[0], tpl.uv)
