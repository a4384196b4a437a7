"""PROTOTYPE helpers shared by the scripts in this folder (not used by the pipeline)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def tie_arc(template: Path = Path("data/templates/tie.ply")) -> np.ndarray:
    """The tie template's keypoint arc lengths (m, from u = 0): ``KeypointDetector(keypoint_arc=...)``
    needs them for the params' default ``decode.position: ruler``."""
    from tiebot.cloth.template import load_template

    return load_template(template).keypoint_arclength()
