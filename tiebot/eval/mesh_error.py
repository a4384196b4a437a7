"""Errors of an estimated mesh sequence against the truth (the paper's Table 2 metrics).

The estimator's template and the demo's mesh are different triangulations of the same cloth,
so the truth is carried to the estimator's vertices through the material coordinates (UV)
before the per-vertex distances are taken.
"""

from __future__ import annotations

import numpy as np

from tiebot.cloth.material import transfer
from tiebot.cloth.template import ClothTemplate
from tiebot.cloth.topology import gauss_code


def vertex_error(estimate: np.ndarray, tpl: ClothTemplate, truth: np.ndarray, truth_tpl: ClothTemplate) -> float:
    """Mean per-vertex L2 distance (m) of ``estimate`` (V, 3) on ``tpl`` to ``truth`` (V', 3) on
    ``truth_tpl``, matched by UV."""
    return float(np.linalg.norm(estimate - transfer(truth_tpl.uv, truth_tpl.faces, truth, tpl.uv), axis=1).mean())


def same_crossings(estimate: np.ndarray, tpl: ClothTemplate, truth: np.ndarray, truth_tpl: ClothTemplate,
                   merge_distance: float = 0.03) -> bool:
    """Whether the midlines' Gauss codes (crossings, over/under, order) are the same."""
    return gauss_code(estimate[tpl.midline], merge_distance).same_as(gauss_code(truth[truth_tpl.midline], merge_distance))
