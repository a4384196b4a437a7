# tiebot parameters. Validated at load (tiebot/config.py): unknown keys and bad values fail.
# Units: metres, seconds, radians. Switch size with `profile` (see docs/params.md):
#   dvc exp run -S profile=paper
profile: cpu            # cpu (default, 2 cores: about 1.5 h from scratch, README) | paper (paper-size, GPU when present)
seed: 0
device: cpu             # cpu | cuda

camera:                 # overhead RGB-D camera, like the paper's Kinect; 75 x 59 deg (Azure Kinect NFOV: 75 x 65)
  width: 800            # 640 x 480 at this focal length cut off 1-7 % of every tie case's vertices in every frame (tips, the fold's lifted tip)
  height: 600
  fx: 525.0
  fy: 525.0
  cx: 399.5
  cy: 299.5
  near: 0.05
  far: 5.0
  eye: [0.0, -0.45, 1.05]
  target: [0.0, 0.0, 0.0]
  up: [0.0, 1.0, 0.0]

template:
  tie:
    length: 1.45
    wide_width: 0.085
    narrow_width: 0.035
    rows: 79            # (rows - 1) divisible by (num_candidates - 1): candidates exactly evenly spaced
    cols: 5
    keypoint_fractions: [0.03, 0.25, 0.5, 0.75, 0.97]
    num_candidates: 40
  towel:
    width: 0.45
    length: 0.75
    rows: 25
    cols: 15
    num_candidates: 40

sim:                    # Newton SolverVBD (tiebot/cloth/sim.py)
  dt: 0.0033333333      # s, ≈ 1/300 (see docs/demo.md: the scripted knot is sensitive to dt)
  iterations: 10
  self_contact_margin: 0.003
  self_contact_gap: 0.002
  contact_filter_rings: 1   # the default 2 leaves intersections in tight creases
  vertex_contact_buffer: 64
  edge_contact_buffer: 128
  bvh_rebuild_interval: 10
  particle_radius: 0.002
  table_contact_ke: 100000.0
  table_contact_kd: 0.01
  max_speed: 0.4        # m/s, grasped regions along paths
  max_angular_speed: 2.0
  settle_speed: 0.003   # m/s, mean vertex speed
  settle_max_steps: 450
  graph_capture: true   # replay each step from a captured Warp graph (bit-identical; 2 CPU cores: 1.3x steps/s, HFM 1.6x); false: kernel by kernel

tie_material:           # the estimator's tie (the demo's tie differs on purpose)
  density: 0.55         # kg/m²
  tri_ke: 10000.0
  tri_ka: 10000.0
  tri_kd: 0.00001
  bending: 0.0004       # N·m
  edge_kd: 0.000001
  friction: 0.6

towel_material:
  density: 0.28
  tri_ke: 5000.0
  tri_ka: 5000.0
  tri_kd: 0.00001
  bending: 0.000008
  edge_kd: 0.000001
  friction: 0.7

demo:                   # synthetic demonstrations (stage demo)
  cases: [knot, flip, ring_lift, fold, towel]
  tie: {length: 1.45, wide_width: 0.085, narrow_width: 0.035, rows: 71, cols: 5}
  tie_material: {density: 0.6, tri_ke: 10000.0, tri_ka: 10000.0, tri_kd: 0.00001, bending: 0.0005, edge_kd: 0.000001, friction: 0.6}
  towel: {width: 0.45, length: 0.75, rows: 21, cols: 13}
  towel_material: {density: 0.3, tri_ke: 5000.0, tri_ka: 5000.0, tri_kd: 0.00001, bending: 0.00001, edge_kd: 0.000001, friction: 0.7}
  frame_interval: 0.15  # s of simulated time between recorded frames
  check_interval: 10    # steps between self-intersection checks
  workers: 2            # parallel processes (one per core)

render:
  texture_size: 1024
  front_color: [178, 34, 40]
  back_color: [40, 62, 150]
  table_color: [205, 200, 190]
  side_offset: 0.0003
  view_margin: 1.15

segment:                # stage segment (tiebot/perception/segment.py); pixels and metres
  method: classical     # classical (no weights) | sam (needs weights: a local checkpoint path)
  weights: null
  model_type: vit_b
  prompt: null          # e.g. {box: [u0, v0, u1, v1]} or {points: [[u, v]]}: where the tie is in frame 0
  plane_threshold: 0.004
  plane_iterations: 500
  seed_height: 0.0015   # first frame: tie pixels stand this far above the table plane
  max_first_height: 0.03
  first_region_share: 0.2
  table_components: 3
  table_sigma: 4.0
  depth_edge: 0.005     # a depth jump this large separates objects (a hand from the tie it holds)
  fb_tolerance: 1.5
  keep_overlap: 0.3
  max_tie_height: 0.25  # regions reaching higher are arms
  hand_gap: 0.03        # a region touching an arm less than this below it is the arm's hand (palm 1.1 cm, cloth 6-11 cm)
  tie_components: 4
  tie_sigma: 3.0
  refit_every: 5
  recover_radius: 40
  recover_share: 0.7
  min_region: 20
  min_area: 60
  sample_every: 2

match:                  # stage match (tiebot/perception/match.py)
  method: flow          # flow (OpenCV DIS, no weights) | loftr (kornia; needs weights)
  weights: null
  grid_step: 3
  fb_tolerance: 1.0
  depth_edge: 0.006
  neighbours: 12
  motion_tolerance: 0.004
  max_matches: 2000

keypoints:              # stages keypoints, keypoint_table (oriented keypoints; docs/keypoints.md)
  device: cpu           # training device: cpu | cuda | auto
  net:                  # PointNet++ (tiebot/nets/pointnet2.py); radii in m
    points: 1024
    colour: true        # RGB input: a tie's two sides differ in colour, not in shape
    hand: false         # the hand's points join the cloud, flagged (tiebot/perception/hand.py). Table 3 chain, two draws (seed 0 / seed 7 on one thread), off -> on: all 0.0271 -> 0.0262 / 0.0314 -> 0.0341 m; hidden 0.0886 -> 0.0708 / 0.0997 -> 0.0829; in view 0.0118 -> 0.0150 / 0.0143 -> 0.0220: the hidden tip gains what the cloth in view loses (docs/keypoints.md, "The hand as input")
    hand_points: 0      # with hand: this many hand points sampled on top of the 1024 of cloth (0: one pool). 256, the same two draws: all 0.0300 / 0.0313 m, in view 0.0172 / 0.0226, hidden 0.0814 / 0.0660: the cloth in view loses even at full density (docs/keypoints.md)
    sa: [[256, 0.05, 16, [32, 32, 64]], [64, 0.15, 16, [64, 64, 128]], [16, 0.4, 16, [128, 128, 256]], [0, 0.0, 0, [256, 256]]]
    fp: [[256, 256], [256, 128], [128, 128], [128, 64]]
    head: 64
    votes: true         # also every point's vote for each keypoint's z and x axes (decode axes: vote; docs/keypoints.md, "Axes by votes")
    position_votes: true  # also every point's offset to each keypoint, on detached features: trains that head alone, so decode.position is a decode-only switch on the pipeline's own checkpoints (docs/keypoints.md, "Position votes")
    offset_scale: 0.05  # m: the offset head's unit
  data:                 # shapes simulated near a mesh (tiebot/real2sim/keypoint_data.py)
    shapes: 16
    views: 3
    controls: 2
    move: 0.06          # m: about the motion of a grasped point between frames, and more
    lift: 0.05
    turn: 0.4
    grasp_radius: 0.015
    hold_steps: 90
    release_share: 0.5
    release_steps: 90
    rs_shapes: 32
    rs_rounds: 2
    rs_scale: 2.0       # RS moves are 2x larger: random shapes of the initial tie, not near one
    sigma: 0.037        # m: the paper's 0.15 units x 0.2469 m/unit (its tie1 data)
    camera_shift: 0.05
    camera_tilt: 0.08
    depth_noise: 0.001
    occlude_share: 0.5    # clouds in which a rendered hand holds each control, as in the demo (a 4.5 cm hole before; docs/keypoints.md)
    occluder: hand
    side_swap: 0.5      # views with the tie turned over (front/back swapped): z must follow colour
    hide_share: 0.0     # views with one span of the tie (hide_length of u) cut away; 1.0 on frame 20's retrain (450 steps): its demo cloud 0.0369 -> 0.0398 m, a clean render with u > 0.85 cut 0.082 -> 0.112: no help (docs/keypoints.md, "Hidden extent")
    hide_length: [0.1, 0.3]
    workers: 2
  train:
    lr: 0.003           # the paper's 1e-4 needs its 80 epochs (paper profile); 400 CPU steps need more
    batch: 24
    steps: 600
    retrain_steps: 150
    warmup: 0.05
    direction_weight: 0.1
    positive_weight: 10.0 # L2 weighted 1 + 10 x label: plain L2 left the narrow tip at p <= 0.02 on front-up views (Table 3 frame 78: 0.266 -> 0.006 m; docs/keypoints.md)
    noise: 0.002
    scale: [0.9, 1.1]
    rotate: 0.3         # rad about the vertical: shapes near the estimate keep its pose
    tilt: 0.05
    colour_jitter: 0.2
    shift: 0.0          # m: horizontal translation of the centred cloud; 0.04 on frame 20's retrain: the cut render 0.082 -> 0.092 m, no help
    offset_weight: 1.0  # the position-vote offset loss (it trains only the offset head: detached)
    vote_width: 3.0     # offsets learnt by points within about 3 sigma (11 cm) along the tie: label weight p**(1/9)
  decode:
    top_share: 0.05
    position: ruler     # ruler: keypoints 1-4 among the top points at their arc length from the decoded wide tip, along the cloud (the net slides them towards the wide tip where a hand hides the narrow end). Same checkpoints (9fc353f), top -> ruler: Table 3 Iterative 0.0392 -> 0.0271 m, RS 0.0835 -> 0.0467, Initial 0.0989 -> 0.0516; the initial detector over every 4th frame: knot 0.095 -> 0.069, ring_lift 0.123 -> 0.095, fold 0.162 -> 0.146, flip 0.034 -> 0.025 (docs/keypoints.md, "Hidden extent"). top: the paper's; vote: the offset head's votes
    ruler_tau: 0.02     # m: tolerance on the arc length (0.01: 0.0292 m; 0.02: 0.0271, 16 neighbours)
    ruler_edge: 0.03    # m: the cloud graph's longest edge (0.02-0.05: within 1 mm)
    ruler_neighbours: 16  # edges per point (8: 0.0293 m; 16: 0.0271; 24: 0.0271)
    axes: vote          # vote: the top share's votes for the keypoint's own axes (paired, same checkpoints, Table 3 Iterative z / x: seed 0 24.6 / 31.8 -> 18.9 / 15.6 deg, seed 1 24.4 / 34.1 -> 13.3 / 12.9); top: the top share's own axes, weighted by p**axis_power; ball: every point within axis_radius (the 3 cm ball: Table 3 z / x 22.9 / 27.9 deg, top p**16: 19.6 / 22.7, same checkpoints)
    axis_power: 16
    axis_radius: 0.03
  eval:
    case: knot
    frames: 4
    real: ../shared/data/tiebot-web/tie1


mesh_sequence:          # stages mesh_align, mesh_sequence, real2sim_table (HFM; docs/real2sim.md)
  methods: [ours, no_fm, no_kp, no_lf, cpd]
  workers: 2            # a segment's methods run side by side (one per core)
  retrain_methods: [ours, no_fm, no_lf]
  hfm:
    match_radius: 0.025   # m; 1 cm lost the matches of a part the estimate lags behind (knot-2: 0.0740 -> 0.0704 m, Gauss code 67 -> 100 %)
    max_controls: 40
    max_displacement: 0.15
    visible_layer: false  # a match takes a vertex of the face the camera sees at its point, not the nearest (the layer under it at a fold). 3 draws (means, m): fold-0 0.0407 -> 0.0346, ring_lift-0 0.0143 -> 0.0163, flip-0 0.0087 = 0.0087, knot 0.0349 -> 0.0360: off (docs/real2sim.md)
    static_matches: 0.005  # m: a frame right after a hand lets go (held cloth at t-1, none at t, no hand in view) whose matches move less than this (95th percentile) is also fitted without them, and that fit is kept where its Chamfer distance is lower (by static_gain): still matches pin cloth the estimate slid. Pipeline (Table 2, Ours): fold 0.0207 -> 0.0166, knot 0.0273 -> 0.0270, flip and ring_lift unchanged; paired pipeline draws (retrains in, frames 1-): fold-0 seeds 0-5 mean 0.0211 -> 0.0196 (3 better, 3 worse; 0.0156-0.0241 with it), knot seeds 0-2 0.0276 / 0.0282 / 0.0323 -> 0.0273 / 0.0240 / 0.0323: not a measured gain either way; fold-0's five replay draws a wash, mean 0.0256 -> 0.0258 (docs/real2sim.md, "The settled fold")
    static_gain: 0.15  # share: the fit without matches is kept only where its Chamfer distance is lower by more than this (flip-0 frame 16: 8 % lower and 1 mm worse; fold-0 frame 25: 32 % lower)
    keypoint_radius: 0.02
    keypoint_max_jump: 0.12
    keypoint_max_turn: 0.6
    settle_steps: 60
    chamfer_threshold: 0.01
    max_retrains: 1     # per segment and method: a retrain is ~100 s on 2 cores
    cloud_points: 3000
    cloud_controls: 8     # cloud points the mesh does not explain, pulled per frame; knot-2 w/o KP: 0.0914 m with 0, 0.029-0.030 m with 4, 8 or 16
    cloud_distance: 0.02  # m: farther from the mesh surface than this is unexplained (1 or 2 cm: same within 1.4 mm)
    max_strain: 0.05      # two controls' targets farther apart than 1.05 x their rest distance + strain_tol stretch the tie: the one in most such pairs is dropped, a cloud control takes a vertex that can reach (knot chained 0.050 -> 0.029 m; docs/real2sim.md)
    strain_tol: 0.01      # m
    cloud_vote: true      # the cloud controls take part in the stretch check against the matches (the knot's wide blade: knot-1 0.0076 -> 0.0043 m; docs/real2sim.md)
    retarget_radius: 0.4  # m (rest): a blocked cloud control keeps to the cloth near its nearest vertex (ring_lift's crossing; docs/real2sim.md)
    hand:                 # the hand term: cloth the hand holds out of view moves with the hand's points (tiebot/perception/hand.py)
      min_height: 0.015   # m above the table (z = 0): a non-cloth point higher than this, lower than max_height and within reach of the cloth is the hand
      max_height: 0.6
      reach: 0.15
      min_points: 5
      flow_check: 1.0     # px, the flow's round trip
      max_step: 0.15      # m between frames
      hold_radius: 0.03   # an unseen vertex this near the hand is held, until the cloud sees it again
      seen_distance: 0.01
      hidden_margin: 0.02 # m: the depth of t-1 this far in front of a vertex hides it (fold-0, Ours: 0.0896 -> 0.0488 m; docs/real2sim.md)
      motion: hand        # hand: the held vertices nearest a hand all move by its mean motion; local: each by the median of the hand points within motion_radius (3 draws, Ours, m: ring_lift-0 0.0155 -> 0.0111, fold-0 0.0796 -> 0.0717, knot-2 0.0235 -> 0.0263; docs/real2sim.md)
      hand_gap: 0.05      # m: hand points this near each other are one hand (single linkage)
      seen_rest: null     # m (rest): seen cloth within hold_radius of a hand and this near held cloth moves with the hand too. 0.03, 3 draws (means, m): flip-0 0.0087 -> 0.0075, fold-0 0.0407 -> 0.0352, knot 0.0349 -> 0.0324, ring_lift-0 0.0143 -> 0.0153; Table 2 with it (one run): flip 0.0077 -> 0.0074, ring_lift 0.0131 -> 0.0106, fold 0.0212 -> 0.0574, knot 0.0290 -> 0.0316: off (docs/real2sim.md)
      grow_rest: 0.1      # m (rest): a hand holding cloth starts holding more only this near what it held (another strand under a lifted part stays); null: unlimited. 0.1, 6 draws (means, m): ring_lift-0 0.0131 -> 0.0120 (better in each), fold-0 0.0423 -> 0.0385; 5 knot draws 0.0337 -> 0.0333; flip-0 (3) 0.0087 = (docs/real2sim.md)
      grow_hand_hidden: false # a hand holding cloth does not start holding cloth that seen cloth hides from t-1's camera (another strand under a lifted part). With grow_rest null, draws s0/s1/s2 (m): ring_lift-0 0.0119/0.0100/0.0181 (grow_rest 0.1: 0.0122/0.0098/0.0173), fold-0 0.0219/0.0385/0.0617 (= no limit; grow_rest 0.0339/0.0385/0.0591), flip-0 0.0081/0.0071/0.0082 + 0.0142 (grow_rest 0.0080/0.0090/0.0091 + 0.0089), knot chained s0/s1 0.0300/0.0402 (grow_rest 0.0321/0.0334): not better than grow_rest, off (docs/real2sim.md)
      free_margin: 0.02   # m: a held vertex farther than hold_radius from the hand, with t-1's depth this far behind it (free space), is let go; null: off. 0.02, draws (Ours, means, m): knot chained 3 0.0340 -> 0.0328, fold-0 seeds 1-5 0.0300 -> 0.0256, ring_lift-0 0.0088 -> 0.0083, flip-0 0.0080 =; Table 2 (session 43, one run): knot 0.0332 -> 0.0316, ring_lift 0.0082 -> 0.0078, fold 0.0195 -> 0.0207, flip 0.0077 = (docs/real2sim.md)
      track_share: 0.2    # a hand whose points the flow keeps fewer than this share of moves by the shift of its centroid to frame t's nearest hand (the knot's tip gripper, 8-9 cm a frame at frames 43-44: 3 % and 0 % kept). 0.2, 3 chained knot draws, whole case (m): 0.0318 / 0.0316 / 0.0350 -> 0.0273 / 0.0274 / 0.0336 (Gauss, s1 and s2: 46-48 -> 54-58 %); fold-0 5 draws unchanged; flip-0 0.0080 -> 0.0076, ring_lift-0 0.0083 =; null: off (docs/real2sim.md)
      motion_radius: 0.06 # motion local: a held vertex moves by the median motion of the hand points this near it
  cpd: {alpha: 2.0, beta: 0.1, iterations: 50, points: 1500}
  align: {side: auto, scale: false, settle_steps: 300}
  real: ../shared/data/tiebot-web/tie1   # real tie1: alignment on frame 185, w/o-FM fit frame to frame (null: skip)
  initial_mesh:         # case -> PLY (the template's topology) to start from instead of the alignment, or "truth"
    ring_lift: truth    # (a synthetic demo's first mesh: the paper's hand alignment); the ring lies across itself
  segments:             # one DVC stage each, cut at the demo's phase starts; hfm: per-segment overrides
    knot-0: {case: knot, index: 0, prev: align}
    knot-1: {case: knot, index: 1, prev: knot-0}
    knot-2: {case: knot, index: 2, prev: knot-1}
    knot-3: {case: knot, index: 3, prev: knot-2}
    knot-4: {case: knot, index: 4, prev: knot-3}
    knot-5: {case: knot, index: 5, prev: knot-4}
    flip-0: {case: flip, index: 0, prev: align}
    ring_lift-0: {case: ring_lift, index: 0, prev: align}
    fold-0: {case: fold, index: 0, prev: align}

profiles:
  paper:                # deep-merged over the values above when profile: paper
    device: auto
    demo:
      tie: {rows: 141, cols: 9}
      towel: {rows: 41, cols: 25}
      frame_interval: 0.05
    template:
      tie:
        rows: 157
        cols: 9
      towel:
        rows: 46
        cols: 27
    render:
      texture_size: 2048
    keypoints:          # the paper's appendix: 500 shapes, 80 epochs, Adam 1e-4, batch 24
      device: auto
      net: {points: 2048}
      data: {shapes: 500, views: 1, rs_shapes: 500}
      train: {lr: 0.0001, steps: 1700, retrain_steps: 400}
      eval: {frames: 8}
