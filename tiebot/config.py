"""params.yaml → typed, validated configuration.

Every knob of the pipeline lives in ``params.yaml``. It is validated here at load time:
an unknown key or a value of the wrong type or range fails with the dotted path of the key.

Two sizes share one file. The top level holds the default profile, sized for a 2-core
CPU. ``profiles.<name>`` holds overrides that are deep-merged over it when the top-level
``profile`` switch names them::

    dvc exp run -S profile=paper     # or edit `profile:` in params.yaml

All lengths are metres, angles radians, times seconds.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

Vec3 = tuple[float, float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class CameraConfig(_Strict):
    """Pinhole RGB-D camera. Defaults: an overhead RGB-D camera at 800 x 600, 75 x 59 degrees
    (about an Azure Kinect's narrow mode), which sees the whole tie in every demo frame; at
    640 x 480 and this focal length 1-7 % of every tie case's vertices fell outside the image."""

    width: int = Field(800, gt=0)
    height: int = Field(600, gt=0)
    fx: float = Field(525.0, gt=0, description="focal length, pixels")
    fy: float = Field(525.0, gt=0, description="focal length, pixels")
    cx: float = Field(399.5, description="principal point, pixels (OpenCV convention)")
    cy: float = Field(299.5, description="principal point, pixels (OpenCV convention)")
    near: float = Field(0.05, gt=0, description="near clip plane, m")
    far: float = Field(5.0, gt=0, description="far clip plane, m")
    eye: Vec3 = Field((0.0, -0.45, 1.05), description="camera centre in the world frame, m")
    target: Vec3 = Field((0.0, 0.0, 0.0), description="point the optical axis passes through, m")
    up: Vec3 = Field((0.0, 1.0, 0.0), description="world direction that appears up in the image")

    @model_validator(mode="after")
    def _check(self) -> CameraConfig:
        if self.far <= self.near:
            raise ValueError(f"far ({self.far}) must exceed near ({self.near})")
        if not (0 <= self.cx < self.width and 0 <= self.cy < self.height):
            raise ValueError(f"principal point ({self.cx}, {self.cy}) lies outside the {self.width}x{self.height} image")
        return self


class _GridCloth(_Strict):
    """A cloth meshed as a rows x cols grid whose middle column is the midline."""

    cols: int = Field(5, ge=3, description="vertices across (odd, so a midline column exists)")

    @field_validator("cols")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError(f"must be odd so that a midline column exists, got {v}")
        return v


class TieConfig(_GridCloth):
    """Parametric tie strip (see :mod:`tiebot.cloth.template`)."""

    length: float = Field(1.45, gt=0, description="tip to tip, m")
    wide_width: float = Field(0.085, gt=0, description="blade width at the wide end, m")
    narrow_width: float = Field(0.035, gt=0, description="width at the narrow end, m")
    rows: int = Field(79, ge=40, description="vertex rows along the tie (>= 40 for the grasp candidates)")
    keypoint_fractions: tuple[float, float, float, float, float] = Field(
        (0.03, 0.25, 0.5, 0.75, 0.97),
        description="arc-length fractions (0 = wide tip) of the 5 keypoint vertices along the midline",
    )
    num_candidates: int = Field(40, gt=0, description="evenly spaced midline grasp candidates")

    @model_validator(mode="after")
    def _check(self) -> TieConfig:
        if self.narrow_width > self.wide_width:
            raise ValueError("narrow_width must not exceed wide_width")
        if self.num_candidates > self.rows:
            raise ValueError(f"num_candidates ({self.num_candidates}) exceeds rows ({self.rows})")
        if any(not 0.0 <= f <= 1.0 for f in self.keypoint_fractions) or list(self.keypoint_fractions) != sorted(
            self.keypoint_fractions
        ):
            raise ValueError("keypoint_fractions must be increasing and within [0, 1]")
        return self


class TowelConfig(_GridCloth):
    """Rectangular towel (the paper's appendix: 45 x 75 cm)."""

    width: float = Field(0.45, gt=0, description="short side, m")
    length: float = Field(0.75, gt=0, description="long side, m")
    rows: int = Field(25, ge=3, description="vertex rows along the long side")
    cols: int = Field(15, ge=3, description="vertices across (odd, so a midline column exists)")
    num_candidates: int = Field(40, gt=0, description="grasp candidates evenly spaced along the border")


class TemplateConfig(_Strict):
    tie: TieConfig = TieConfig()
    towel: TowelConfig = TowelConfig()


class MaterialConfig(_Strict):
    """Cloth material for the simulator (Newton VBD). Stiffnesses as Newton defines them."""

    density: float = Field(0.6, gt=0, description="areal density, kg/m² (a 50 g tie)")
    tri_ke: float = Field(1e4, gt=0, description="membrane stretch stiffness")
    tri_ka: float = Field(1e4, gt=0, description="membrane area stiffness")
    tri_kd: float = Field(1e-5, ge=0, description="membrane damping")
    bending: float = Field(5e-4, gt=0, description="bending stiffness B, N·m; edge_ke = B / edge length")
    edge_kd: float = Field(1e-6, ge=0, description="bending damping")
    friction: float = Field(0.6, ge=0, description="cloth–table friction coefficient")


class SimConfig(_Strict):
    """Time stepping and contact handling of :class:`tiebot.cloth.sim.ClothSim`."""

    # ≈ 1/300 s: 1/150 let the knot's tuck intersect. Written out, as verified: the scripted
    # knot is chaotic in dt (docs/demo.md).
    dt: float = Field(0.0033333333, gt=0, description="time step, s")
    iterations: int = Field(10, ge=1, description="VBD iterations per step")
    self_contact_margin: float = Field(0.003, gt=0, description="self-contact interaction distance, m")
    self_contact_gap: float = Field(0.002, ge=0, description="extra detection distance, m")
    contact_filter_rings: int = Field(1, ge=1, le=3, description="ignore self-contacts this many rings apart or closer")
    vertex_contact_buffer: int = Field(64, ge=8)
    edge_contact_buffer: int = Field(128, ge=8)
    bvh_rebuild_interval: int = Field(10, ge=1, description="steps between BVH rebuilds")
    particle_radius: float = Field(0.002, gt=0, description="radius for cloth–table contact, m")
    table_contact_ke: float = Field(1e5, gt=0, description="cloth–table contact stiffness; 1e3 let a dragged tie sink 4 mm")
    table_contact_kd: float = Field(1e-2, ge=0)
    max_speed: float = Field(0.4, gt=0, description="grasped-region speed along paths, m/s")
    max_angular_speed: float = Field(2.0, gt=0, description="grasped-region turn rate, rad/s")
    settle_speed: float = Field(0.003, gt=0, description="settled when the mean vertex speed is below this, m/s")
    settle_max_steps: int = Field(450, ge=1)
    graph_capture: bool = Field(
        True, description="replay each step from a captured Warp graph (bit-identical on CPU); off: launch kernel by kernel"
    )


class RenderConfig(_Strict):
    """Colours are 8-bit RGB. The texture pattern is seeded from the top-level seed."""

    texture_size: int = Field(1024, ge=64, description="texture long side, pixels")
    front_color: tuple[int, int, int] = (178, 34, 40)
    back_color: tuple[int, int, int] = (40, 62, 150)
    table_color: tuple[int, int, int] = (205, 200, 190)
    side_offset: float = Field(3e-4, gt=0, description="half-gap between front and back render layers, m")
    view_margin: float = Field(1.15, ge=1.0, description="template views: frame the bounding box with this margin")


class DemoConfig(_Strict):
    """The synthetic demonstrations (stage ``demo``). The demo's cloth deliberately differs
    from the estimator's template (``template``, ``tie_material``) in resolution and material,
    so that estimation is never tested on its own model."""

    cases: tuple[Literal["knot", "flip", "ring_lift", "fold", "towel"], ...] = ("knot", "flip", "ring_lift", "fold", "towel")
    tie: TieConfig = TieConfig(rows=71, cols=5)
    tie_material: MaterialConfig = MaterialConfig()
    towel: TowelConfig = TowelConfig(rows=21, cols=13)
    towel_material: MaterialConfig = MaterialConfig(density=0.3, bending=1e-5, tri_ke=5e3, tri_ka=5e3, friction=0.7)
    frame_interval: float = Field(0.15, gt=0, description="simulated seconds between recorded frames")
    check_interval: int = Field(10, ge=1, description="steps between self-intersection checks")
    workers: int = Field(2, ge=1, description="cases simulated in parallel processes")


class PromptConfig(_Strict):
    """Where the tie is in the first frame, overriding automatic detection (pixels, (u, v))."""

    box: tuple[float, float, float, float] | None = Field(None, description="u0 v0 u1 v1, the tie lies inside")
    points: tuple[tuple[float, float], ...] | None = Field(None, description="(u, v) pixels on the tie")


class SegmentConfig(_Strict):
    """Stage ``segment`` (tiebot/perception/segment.py). Lengths in m, image sizes in pixels."""

    method: Literal["classical", "sam"] = "classical"
    weights: str | None = Field(None, description="SAM-family checkpoint on local disk (method: sam)")
    model_type: str = Field("vit_b", description="SAM registry key of the checkpoint (method: sam)")
    prompt: PromptConfig | None = None
    plane_threshold: float = Field(0.004, gt=0, description="RANSAC inlier distance to the table plane, m")
    plane_iterations: int = Field(500, ge=10)
    seed_height: float = Field(0.0015, gt=0, description="first frame: the tie stands this far above the plane, m")
    max_first_height: float = Field(0.03, gt=0, description="first frame: higher points are not the tie (hands), m")
    first_region_share: float = Field(0.2, gt=0, le=1, description="first frame: regions this large next to the largest are tie too")
    table_components: int = Field(3, ge=1, le=10, description="Gaussians in the table's colour model (Lab)")
    table_sigma: float = Field(4.0, gt=0, description="colour within this Mahalanobis distance is table-like")
    depth_edge: float = Field(0.005, gt=0, description="depth jump between neighbours that separates objects, m")
    fb_tolerance: float = Field(1.5, gt=0, description="flow carrying the previous mask: round trip error allowed, px")
    keep_overlap: float = Field(0.3, gt=0, le=1, description="share of a region on the previous mask to keep it")
    max_tie_height: float = Field(0.25, gt=0, description="regions reaching higher above the table are arms, m")
    hand_gap: float = Field(
        0.03, gt=0, description="a region touching an arm less than this below it (median, m) is the arm's hand, not tie"
    )
    tie_components: int = Field(4, ge=1, le=10, description="Gaussians in the tie's colour model (Lab)")
    tie_sigma: float = Field(3.0, gt=0, description="colour within this Mahalanobis distance is tie-like")
    refit_every: int = Field(5, ge=1, description="frames between refits of the tie's colour model")
    recover_radius: int = Field(40, ge=0, description="lost regions this close to the last mask may come back, px")
    recover_share: float = Field(0.7, gt=0, le=1, description="share of tie-coloured pixels to bring a region back")
    min_region: int = Field(20, ge=1, description="smallest region brought back, px")
    min_area: int = Field(60, ge=1, description="fewer tie pixels: the frame is flagged as occluded")
    sample_every: int = Field(2, ge=1, description="points: lift every n-th masked pixel (both directions)")


class MatchConfig(_Strict):
    """Stage ``match`` (tiebot/perception/match.py). Lengths in m, image distances in pixels."""

    method: Literal["flow", "loftr"] = "flow"
    weights: str | None = Field(None, description="LoFTR checkpoint on local disk (method: loftr)")
    grid_step: int = Field(3, ge=1, description="flow: one match candidate every n pixels of the mask")
    fb_tolerance: float = Field(1.0, gt=0, description="forward-backward round trip error allowed, px")
    depth_edge: float = Field(0.006, gt=0, description="reject where depth within 1 px varies more, m")
    neighbours: int = Field(12, ge=3, description="3-D neighbours a match's motion is compared with")
    motion_tolerance: float = Field(0.004, gt=0, description="allowed 3-D motion difference to the neighbours' median, m")
    max_matches: int = Field(2000, ge=1, description="keep at most this many (evenly subsampled)")


class KeypointNetParams(_Strict):
    """PointNet++ size (tiebot/nets/pointnet2.py). Radii in m; clouds keep metric scale."""

    points: int = Field(1024, ge=64, description="points per cloud fed to the network")
    colour: bool = Field(True, description="RGB as input features: the two sides differ in colour, not shape")
    hand: bool = Field(False, description="the demonstrator's hand points join the cloud, flagged by one more input feature: "
                       "a hand hides the cloth it holds, and its points show where that cloth is (tiebot/perception/hand.py)")
    hand_points: int = Field(0, ge=0, description="with hand: sample this many of the hand's points on top of `points` of the cloth's, "
                             "so the hand takes no share of the cloth's samples; 0: cloth and hand are sampled as one pool of `points`")
    sa: tuple[tuple[int, float, int, tuple[int, ...]], ...] = Field(
        ((256, 0.05, 16, (32, 32, 64)), (64, 0.15, 16, (64, 64, 128)), (16, 0.4, 16, (128, 128, 256)), (0, 0.0, 0, (256, 256))),
        description="set abstractions: (centres, radius m, neighbours, MLP widths), fine to coarse; 0 centres = global",
    )
    fp: tuple[tuple[int, ...], ...] = Field(
        ((256, 256), (256, 128), (128, 128), (128, 64)), description="feature propagation MLPs, coarse to fine"
    )
    head: int = Field(64, ge=8)
    votes: bool = Field(False, description="also a head where each point votes for every keypoint's axes (decode axes: vote)")
    position_votes: bool = Field(False, description="also a head where each point votes for every keypoint's position "
                                 "(its offset to it, on detached features; decode position: vote)")
    offset_scale: float = Field(0.05, gt=0, description="the offset head's unit, m")

    @model_validator(mode="after")
    def _check(self) -> KeypointNetParams:
        if len(self.fp) != len(self.sa):
            raise ValueError(f"fp needs one entry per sa level ({len(self.sa)}), got {len(self.fp)}")
        if self.sa and self.sa[0][0] > self.points:
            raise ValueError(f"sa[0] samples {self.sa[0][0]} centres from clouds of {self.points} points")
        if self.hand_points and not self.hand:
            raise ValueError(f"hand_points ({self.hand_points}) samples the hand's points: it needs hand: true")
        return self


class KeypointDataParams(_Strict):
    """Training shapes made in the simulator near a mesh (tiebot/real2sim/keypoint_data.py)."""

    shapes: int = Field(16, ge=1, description="simulated shapes per (re)training")
    views: int = Field(3, ge=1, description="rendered clouds per shape (jittered camera)")
    controls: int = Field(2, ge=1, le=5, description="at most this many keypoints moved together")
    move: float = Field(0.06, ge=0, description="largest horizontal move of a control keypoint, m")
    lift: float = Field(0.05, ge=0, description="largest lift of a control keypoint, m")
    turn: float = Field(0.4, ge=0, description="largest turn of a grasped region about the vertical, rad")
    grasp_radius: float = Field(0.015, gt=0, description="grasped patch around a control keypoint, m")
    hold_steps: int = Field(90, ge=1, description="settling steps while still held")
    release_share: float = Field(0.5, ge=0, le=1, description="share of shapes released and settled again")
    release_steps: int = Field(90, ge=1)
    rs_shapes: int = Field(32, ge=1, description="random-sample baseline: shapes around the initial tie")
    rs_rounds: int = Field(2, ge=1, description="random-sample baseline: successive random moves per shape")
    rs_scale: float = Field(2.0, gt=0, description="random-sample baseline: moves, lifts and turns this many times larger")
    sigma: float = Field(0.037, gt=0, description="keypoint label width σ, m (the paper's 0.15 units x 0.2469 m/unit)")
    camera_shift: float = Field(0.05, ge=0, description="camera position jitter, m")
    camera_tilt: float = Field(0.08, ge=0, description="camera direction jitter, rad")
    depth_noise: float = Field(0.001, ge=0, description="Gaussian depth noise, m")
    occlude_share: float = Field(0.5, ge=0, le=1, description="share of clouds in which an occluder holds each control")
    occluder: Literal["hand", "gripper"] = Field("hand", description="what holds the controls there (the demo's hand: tiebot.render.rgbd.Occluder)")
    side_swap: float = Field(0.5, ge=0, le=1, description="share of views with the sides swapped (the tie turned over about its midline)")
    hide_share: float = Field(0.0, ge=0, le=1, description="share of views with one span of the tie (along u) cut from the cloud, "
                              "as a hand or a layer hides it: the keypoints must not follow the visible extent")
    hide_length: tuple[float, float] = Field((0.1, 0.3), description="the hidden span's length, a share of the tie's length (u), drawn uniformly")
    workers: int = Field(2, ge=1, description="simulation processes")

    @model_validator(mode="after")
    def _check(self) -> KeypointDataParams:
        lo, hi = self.hide_length
        if not 0 < lo <= hi < 1:
            raise ValueError(f"hide_length must be two shares 0 < low <= high < 1, got {list(self.hide_length)}")
        return self


class KeypointTrainParams(_Strict):
    """Training (paper appendix table): L2 on probabilities, L1 on directions, Adam, cosine schedule."""

    lr: float = Field(3e-3, gt=0)
    batch: int = Field(24, ge=1)
    steps: int = Field(600, ge=1, description="optimiser steps of the initial training")
    retrain_steps: int = Field(150, ge=1, description="optimiser steps of a warm-started retrain")
    warmup: float = Field(0.05, ge=0, lt=1, description="share of steps with a linear warm-up")
    direction_weight: float = Field(0.1, ge=0, description="weight of each L1 direction loss")
    positive_weight: float = Field(10.0, ge=0, description="probability L2 weighted 1 + this x label: the few points "
                                   "near a keypoint keep their gradient where the sigmoid saturated (0: the paper's plain L2)")
    noise: float = Field(0.002, ge=0, description="augmentation: Gaussian point noise, m")
    scale: tuple[float, float] = Field((0.9, 1.1), description="augmentation: uniform random scale")
    rotate: float = Field(0.3, ge=0, description="augmentation: largest turn about the vertical, rad")
    tilt: float = Field(0.05, ge=0, description="augmentation: largest tilt, rad")
    colour_jitter: float = Field(0.2, ge=0, description="augmentation: brightness change, share")
    shift: float = Field(0.0, ge=0, description="augmentation: horizontal translation of the centred cloud, "
                         "Gaussian std, m: the centroid moves with what a hand hides, and a net that reads "
                         "keypoints off centred coordinates moves them with it")
    offset_weight: float = Field(1.0, ge=0, description="weight of the position-vote offset loss (net.position_votes)")
    vote_width: float = Field(3.0, gt=0, description="position votes are learnt by points within about this many "
                              "label widths σ of a keypoint (the loss weight p**(1/vote_width²))")


class KeypointDecodeParams(_Strict):
    """Inference decoding (paper appendix): top share per keypoint, weighted mean, neighbour axes."""

    top_share: float = Field(0.05, gt=0, le=1)
    position: Literal["top", "vote", "ruler"] = Field(
        "top", description="top: the weighted mean of the top share's points (the paper); vote: the weighted mean of "
                           "the positions those points vote for (needs keypoints.net.position_votes); ruler: keypoints "
                           "1-4 among the points at their arc length from the decoded wide tip, along the cloud "
                           "(tiebot/perception/keypoint_ruler.py)")
    ruler_tau: float = Field(0.02, gt=0, description="position ruler: tolerance on a keypoint's arc length, m")
    ruler_edge: float = Field(0.03, gt=0, description="position ruler: the cloud graph's longest edge, m")
    ruler_neighbours: int = Field(16, ge=1, description="position ruler: the cloud graph's edges per point")
    axes: Literal["top", "ball", "vote"] = Field(
        "top", description="top: the axes average the top share's predictions, weighted by p**axis_power; "
                           "ball: they average every prediction within axis_radius of the keypoint")
    axis_power: float = Field(16.0, ge=0, description="exponent of the probabilities weighting the axes (axes: top)")
    axis_radius: float = Field(0.03, gt=0, description="axes average the predictions within this distance, m (axes: ball)")


class KeypointEvalParams(_Strict):
    """Table 3: held-out true shapes along a demonstration."""

    case: Literal["knot", "flip", "ring_lift", "fold"] = "knot"
    frames: int = Field(4, ge=1, description="test frames, evenly spaced after frame 0")
    real: str | None = Field("../shared/data/tiebot-web/tie1", description="the paper's real tie1 data (null: skip)")


class KeypointsConfig(_Strict):
    """Stages ``keypoints`` and ``keypoint_table`` (oriented keypoints, paper Sec. 3.1)."""

    device: Literal["cpu", "cuda", "auto"] = Field("cpu", description="training device")
    net: KeypointNetParams = KeypointNetParams()
    data: KeypointDataParams = KeypointDataParams()
    train: KeypointTrainParams = KeypointTrainParams()
    decode: KeypointDecodeParams = KeypointDecodeParams()
    eval: KeypointEvalParams = KeypointEvalParams()

    @model_validator(mode="after")
    def _check(self) -> KeypointsConfig:
        if self.decode.axes == "vote" and not self.net.votes:
            raise ValueError("keypoints.decode.axes 'vote' needs keypoints.net.votes: true (the vote head)")
        if self.decode.position == "vote" and not self.net.position_votes:
            raise ValueError("keypoints.decode.position 'vote' needs keypoints.net.position_votes: true (the offset head)")
        return self


class HandConfig(_Strict):
    """The demonstrator's hand (tiebot/perception/hand.py) and the cloth it holds (the hand term
    of tiebot/real2sim/hfm.py); distances in m."""

    min_height: float = Field(0.015, ge=0, description="non-cloth points higher than this above the table (z = 0) may be the hand")
    max_height: float = Field(0.6, gt=0, description="and lower than this")
    reach: float = Field(0.15, gt=0, description="and within this of the cloth seen")
    min_points: int = Field(5, ge=1, description="fewer hand points than this: no hand seen")
    flow_check: float = Field(1.0, gt=0, description="px: flow round-trip error above this drops a hand pixel")
    max_step: float = Field(0.15, gt=0, description="a hand point moving farther between frames is dropped")
    hold_radius: float = Field(0.03, gt=0, description="a vertex unseen and this near a hand point is held by the hand")
    seen_distance: float = Field(0.01, gt=0, description="a vertex within this of the cloud is seen (and let go)")
    hidden_margin: float | None = Field(0.02, gt=0, description="a vertex behind the depth of t-1 by more than this is hidden (under the hand or a lifted layer) and unseen, whatever the cloud; null: only the cloud decides")
    motion_radius: float = Field(0.06, gt=0, description="motion 'local': a held vertex moves by the median motion of the hand points within this")
    motion: Literal["hand", "local"] = Field("hand", description="hand: the held vertices nearest one hand all move by that hand's mean motion; local: each by the median motion of the hand points within motion_radius (pins neighbours apart: held edges stretched up to 6.8x on ring_lift)")
    hand_gap: float = Field(0.05, gt=0, description="motion 'hand': hand points within this of each other are one hand (single linkage)")
    seen_rest: float | None = Field(None, gt=0, description="seen cloth within hold_radius of a hand point and within this rest distance of a held vertex moves with the hand too (the seen end of a carried part); null: off")
    grow_rest: float | None = Field(None, gt=0, description="m of rest distance: a hand already holding cloth starts holding more only within this of cloth it held "
                                    "the frame before (another strand hidden under a lifted part stays where it is); null: off")
    grow_hand_hidden: bool = Field(False, description="a hand already holding cloth does not start holding cloth that seen cloth hides from frame t-1's camera "
                                   "(another strand under a lifted part), only cloth the hand hides or the cloud misses")
    free_margin: float | None = Field(None, gt=0, description="a held vertex farther than hold_radius from every hand point, where frame t-1's depth lies more "
                                      "than this behind it (free space: nothing hid it), is let go; null: off")
    track_share: float | None = Field(None, gt=0, le=1, description="a hand (single-linkage cluster of frame t-1's hand points, hand_gap) whose "
                                      "points the flow keeps fewer than this share of moves by the shift of its centroid to the nearest hand of "
                                      "frame t within max_step, if that one has between half and twice its points (fast hands defeat the flow's "
                                      "round trip); null: off")


class HFMConfig(_Strict):
    """One HFM step (tiebot/real2sim/hfm.py); distances in m."""

    match_radius: float = Field(0.01, gt=0, description="a match point takes the nearest mesh vertex within this")
    max_controls: int = Field(40, ge=1, description="match-driven control vertices per frame (farthest-point spread)")
    max_displacement: float = Field(0.15, gt=0, description="matches moving farther between frames are dropped")
    visible_layer: bool = Field(False, description="a match point takes a vertex of the face the camera sees there (the first face of the "
                                "last estimate on the ray from the camera through the point, if within match_radius of it), else none; "
                                "false: the nearest vertex, which at a fold or crossing may lie on the layer under the one seen")
    static_matches: float | None = Field(None, gt=0, description="m: a frame right after a hand lets go (held cloth at t-1, none at "
                                         "t, no hand in view) whose matches' 95th-percentile "
                                         "displacement is under this is also fitted without them, and that fit is kept where its "
                                         "Chamfer distance is lower (still matches pin cloth the estimate misplaced); null: off")
    static_gain: float = Field(0.0, ge=0, lt=1, description="share: with static_matches, the fit without matches is kept only where "
                               "its Chamfer distance is lower by more than this share of the fit with them (a slightly lower "
                               "Chamfer mean is not a smaller error: docs/real2sim.md, \"The settled fold\")")
    keypoint_radius: float = Field(0.02, gt=0, description="region pulled by a key vertex (rest distance)")
    keypoint_max_jump: float = Field(0.12, gt=0, description="detections farther than this from the last estimate are dropped")
    keypoint_max_turn: float = Field(0.6, gt=0, description="rad: detected frames turned further from the estimate's are used for position only")
    settle_steps: int = Field(60, ge=1, description="simulator steps while the controls are held at their targets")
    chamfer_threshold: float = Field(0.01, gt=0, description="cloud-to-mesh Chamfer distance that triggers a retrain")
    max_retrains: int = Field(1, ge=0, description="retrains per segment and method (each costs about 100 s on 2 cores)")
    cloud_points: int = Field(3000, ge=100)
    cloud_controls: int = Field(8, ge=0, description="cloud points the mesh does not explain, pulled per frame (farthest-point spread); 0: off")
    cloud_distance: float = Field(0.02, gt=0, description="a cloud point farther than this from the mesh surface is unexplained")
    max_strain: float | None = Field(
        0.05, ge=0, description="two controls whose targets lie farther apart than (1 + max_strain) x their rest distance "
        "+ strain_tol would stretch the cloth: the control in the most such pairs is dropped until none is (None: off)")
    strain_tol: float = Field(0.01, ge=0, description="m allowed beyond max_strain between two controls' targets (the matches' noise)")
    cloud_vote: bool = Field(True, description="with max_strain, the cloud controls (at their nearest vertices) take part in the stretch check "
                             "as voters against the matches (not the hand's): a match in more conflicts than any other control is dropped, a cloud control never")
    retarget_radius: float | None = Field(
        0.4, gt=0, description="m of rest (material) distance: a cloud control the stretch check blocks takes a vertex within this of its "
        "nearest vertex, the cloth that slid there, never another strand of a crossing lying under its point (None: any vertex)")
    hand: HandConfig = Field(default_factory=HandConfig, description="the hand term: cloth the hand holds out of view moves with it")


class CPDConfig(_Strict):
    """The non-rigid coherent point drift baseline (pycpd)."""

    alpha: float = Field(2.0, gt=0, description="motion coherence weight (pycpd's alpha)")
    beta: float = Field(0.1, gt=0, description="Gaussian kernel width, m (pycpd's beta)")
    iterations: int = Field(50, ge=1)
    points: int = Field(1500, ge=100, description="cloud points registered to")


class AlignConfig(_Strict):
    """Automatic initial alignment (tiebot/real2sim/align.py)."""

    side: Literal["auto", "front", "back"] = Field("auto", description="side up: auto = the nearer of render.front/back_color")
    scale: bool = Field(False, description="scale the template to the tie seen (real data); the synthetic demo's tie is the template's size")
    settle_steps: int = Field(300, ge=1)


class SegmentSpec(_Strict):
    """One DVC stage of mesh_sequence: segment ``index`` of demonstration ``case``."""

    case: str
    index: int = Field(ge=0)
    prev: str = Field(description="where it starts: 'align' for segment 0, else '<case>-<index - 1>' (a DVC dependency)")
    hfm: dict[str, Any] = Field(default_factory=dict, description="overrides of mesh_sequence.hfm for this segment only")

    @model_validator(mode="after")
    def _check(self) -> SegmentSpec:
        unknown = set(self.hfm) - set(HFMConfig.model_fields)
        if unknown:
            raise ValueError(f"unknown hfm keys {sorted(unknown)}")
        want = "align" if self.index == 0 else f"{self.case}-{self.index - 1}"
        if self.prev != want:
            raise ValueError(f"prev must be {want!r} for segment {self.index} of {self.case}")
        return self


class MeshSequenceConfig(_Strict):
    """Stages mesh_align, mesh_sequence and real2sim_table (docs/real2sim.md)."""

    methods: tuple[str, ...] = ("ours", "no_fm", "no_kp", "no_lf", "cpd")
    workers: int = Field(2, ge=1, description="processes running a segment's methods side by side")
    retrain_methods: tuple[str, ...] = Field(("ours", "no_fm", "no_lf"), description="methods that retrain their detector on drift")
    hfm: HFMConfig = HFMConfig()
    cpd: CPDConfig = CPDConfig()
    align: AlignConfig = AlignConfig()
    initial_mesh: dict[str, str] = Field(default_factory=dict, description="case -> a PLY of the template's topology, or 'truth' (a synthetic demo's first mesh by UV, the paper's hand alignment): frame 0, instead of the automatic alignment")
    segments: dict[str, SegmentSpec] = Field(default_factory=dict, description="<case>-<k> -> segment k of the case (its phase k)")
    real: str | None = Field(None, description="the tie1 folder of the paper's data (alignment and w/o-FM fit on real clouds), or null")

    @model_validator(mode="after")
    def _check(self) -> MeshSequenceConfig:
        known = {"ours", "no_fm", "no_kp", "no_lf", "cpd"}
        if set(self.methods) - known:
            raise ValueError(f"unknown methods {sorted(set(self.methods) - known)} (known: {sorted(known)})")
        for key, spec in self.segments.items():
            if key != f"{spec.case}-{spec.index}":
                raise ValueError(f"segment {key!r} must be named '{spec.case}-{spec.index}'")
            try:  # a wrong nested override (hfm.hand.*) fails at load, not when its stage runs
                self.segment_hfm(key)
            except ValidationError as exc:
                raise ValueError(f"segments.{key}.hfm: {exc.errors()[0]['loc']}: {exc.errors()[0]['msg']}") from None
        return self

    def segment_hfm(self, key: str) -> HFMConfig:
        """``hfm`` with segment ``key``'s overrides deep-merged in (``{hand: {hold_radius: ..}}``
        changes that radius only; the other hand settings stay as ``hfm.hand`` has them)."""
        overrides = self.segments[key].hfm if key in self.segments else {}
        return HFMConfig.model_validate(_deep_merge(self.hfm.model_dump(), overrides))


class Config(_Strict):
    """The whole params.yaml, after the selected profile was merged in."""

    profile: str = "cpu"
    seed: int = Field(0, ge=0)
    device: Literal["cpu", "cuda", "auto"] = Field("cpu", description="simulator device; auto = cuda when present")
    camera: CameraConfig = CameraConfig()
    template: TemplateConfig = TemplateConfig()
    sim: SimConfig = SimConfig()
    tie_material: MaterialConfig = MaterialConfig(density=0.55, bending=4e-4)
    towel_material: MaterialConfig = MaterialConfig(density=0.28, bending=8e-6, tri_ke=5e3, tri_ka=5e3, friction=0.7)
    demo: DemoConfig = DemoConfig()
    render: RenderConfig = RenderConfig()
    segment: SegmentConfig = SegmentConfig()
    match: MatchConfig = MatchConfig()
    keypoints: KeypointsConfig = KeypointsConfig()
    mesh_sequence: MeshSequenceConfig = MeshSequenceConfig()
    profiles: dict[str, dict[str, Any]] = Field(default_factory=dict)


class ConfigError(ValueError):
    """params.yaml is missing, malformed, or has a wrong key or value."""


def _deep_merge(base: dict[str, Any], override: dict[str, Any], path: str = "") -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value, f"{path}{key}.")
        else:
            out[key] = copy.deepcopy(value)
    return out


def _validate(merged: dict[str, Any], source: str, profile: str) -> Config:
    try:
        return Config.model_validate(merged)
    except ValidationError as exc:
        lines = []
        for err in exc.errors():
            key = ".".join(str(p) for p in err["loc"])
            lines.append(f"  {key}: {err['msg']} (got {err.get('input')!r})")
        raise ConfigError(f"{source} (profile {profile!r}): invalid parameters\n" + "\n".join(lines)) from None


def resolve(raw: dict[str, Any], source: str = "params") -> Config:
    """Validate a raw params mapping, merging in the profile it selects.

    Args:
        raw: the mapping as parsed from YAML.
        source: name used in error messages (usually the file path).

    Raises:
        ConfigError: naming the offending dotted key.
    """
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: top level must be a mapping, got {type(raw).__name__}")
    profile = raw.get("profile", "cpu")
    profiles = raw.get("profiles", {}) or {}
    merged = raw
    if profile != "cpu":
        if profile not in profiles:
            raise ConfigError(f"{source}: profile {profile!r} is not defined under 'profiles' (have: {sorted(profiles)})")
        merged = _deep_merge(raw, profiles[profile])
    cfg = _validate(merged, source, profile)
    # Validate every profile too, so that a typo in the paper profile fails on the CPU as well.
    for name, override in profiles.items():
        if not isinstance(override, dict):
            raise ConfigError(f"{source}: profiles.{name} must be a mapping of overrides")
        _validate(_deep_merge(raw, override), source, name)
    return cfg


def load(path: str | Path = "params.yaml") -> Config:
    """Load and validate params.yaml.

    Raises:
        ConfigError: if the file is missing, is not YAML, or a key or value is wrong.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: parameter file not found") from None
    try:
        raw = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    return resolve(raw, str(path))
