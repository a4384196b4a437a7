"""PROTOTYPE (not used by the pipeline): replay one segment of one method from its stored start
(the previous segment's last mesh and grasp, or the alignment), with an optional variant of the
HFM loop, and compare the per-frame error with the stored run's. No retrain (Table 2's runs
never retrained: frames.csv).

    python scripts/prototypes/replay_segment.py fold-0 --method ours [--variant guard_keeps_hand]
    # a variant chained over segments: each starts from the variant's own previous segment
    python scripts/prototypes/replay_segment.py knot-3 --variant free_space --start /tmp/c/knot-2 --save /tmp/c/knot-3

Variants:
    guard_keeps_hand: the topology guard never drops the hand's controls (it drops the cloud
        controls near the new intersections, or all of them, as before).
    hand_near_only: a held vertex is let go once no hand point is within ``motion_radius``
        (also when the hand is not seen), instead of staying pinned or following the whole
        hand's median motion.
    hand_unseen_release: as hand_near_only, only in frames with no hand in view (the
        pipeline's behaviour since 5a1c802, so now the same as no variant).
    hand_far_release: as hand_near_only, only in frames with the hand in view.
    hand_new_grasps: a vertex is newly held only if the cloud saw it the frame before (it just
        went out of sight by the hand); one long unseen is where the estimate is wrong, and
        holding it would pin it there.
    free_space: a keypoint whose region, after the fit, lies where the camera sees past it
        (the frame's depth more than ``--margin`` behind the vertex, at more than ``--share``
        of the region's vertices) is dropped and the frame refitted: cloth in plain view of
        the camera where the camera sees the table is a misdetection.
    free_space_cmp: as free_space, but against the same frame fitted without keypoints: a
        keypoint is dropped when its region's share seen through exceeds that region's share in
        the fit without keypoints by more than ``--share`` (a region roughly right but turned
        overhangs the cloth's edges as much as the estimate without it does).
    kp_after_hand: a keypoint whose region holds a vertex the hand holds is not used (matches,
        then the hand, then keypoints), instead of the key region overriding the hand's motion.
    (guard_kp_first, measured 2026-12-16 and removed: the topology guard's keypoints-first
        order, the pipeline's behaviour since e4b9170, so no variant reproduces it.)
    cloud_side: the cloud term also counts as unexplained a cloud point whose colour says which
        side of the tie it shows (chroma nearer ``render.front_color`` or ``back_color`` by
        ``--side-ratio``) where no surface point within ``cloud_distance`` shows that side to the
        camera, and pulls the nearest free vertex that shows it. Measured 2026-12-16 (Ours,
        stored starts, stored -> variant, m): fold-0 0.0896 -> 0.0803, ring_lift-0 0.0141 ->
        0.0130, knot-4 0.0929 -> 0.0690, but flip-0 0.0110 -> 0.0119, knot-2 0.0283 -> 0.0358,
        knot-3 0.0603 -> 0.0671 (knot-0, -1, -5 within 0.1 mm): not adopted. The fold's tip is
        left 46 cm behind the hand by frame 22; 8 pulls a frame of at most 15 cm, each on the
        nearest vertex, crumple the narrow half rather than lay it out.
    hand_depth_seen: a vertex also counts as unseen where frame t-1's depth lies more than
        ``--margin`` in front of it (under the hand or a lifted layer); ``--variant-hidden grasp``
        lets the hand newly hold such vertices, ``keep`` only keeps holding them. Measured
        2026-12-16 with --margin 0.02 (Ours, stored starts, stored -> variant, m): grasp fold-0
        0.0896 -> 0.0488, knot-4 0.0929 -> 0.0907, ring_lift-0 0.0141 -> 0.0161, the rest within
        0.2 mm; keep fold-0 0.0892, ring_lift-0 0.0141. Adopted (grasp) as hand.hidden_margin
        in 1c13da5 and removed here: the pipeline now does what ``grasp`` did (compare with
        ``mesh_sequence.hfm.hand.hidden_margin: null`` in params.yaml).
    oracle_matches: every match's target is replaced by where the material its start pixel
        shows truly is at t (the demo's UV and mesh): an upper bound for the match stage.
        Measured 2026-12-16 (Ours, fold-0): 0.0488 -> 0.0825 m (docs/real2sim.md: perfect
        matches do not fix the fold).
    guard_cands: no change to the loop; logs, for each frame the topology guard redoes, the first
        fit and every redo the guard tries (in its order, hfm._guard's docstring), each with its
        intersections, Chamfer both ways, true error and cloud + hand controls, and its choice.
    (guard_chamfer, measured 2026-12-18 and removed; in this script at 54fa38d: the guard's
        choice by fit, adopted with ``--penalty 1``, i.e. fewest intersections added first: the
        pipeline's since 54fa38d. ``--penalty 0``, Chamfer alone, piled up 173 intersecting
        pairs by knot-4; ``--drop-matches`` changed nothing on knot-2. docs/real2sim.md step 6.)
    guard_log: no change to the loop; logs, for each frame the topology guard redoes, the new
        intersecting pairs, how many of the hand's held vertices lie near them, and the u range
        of the vertices near them.
    kp_blend: a key region moves only ``--weight`` of the way to its detection (position and
        turn), hedging a detector that is right about a third of the time where HFM uses it.
        Measured 2026-12-16 with --weight 0.5 (Ours, stored starts, stored -> variant, m):
        ring_lift-0 0.0161 -> 0.0135, but flip-0 0.0110 -> 0.0114, knot-2 0.0281 -> 0.0340,
        fold-0 0.0488 -> 0.0703: not adopted.
    perturb: no change to the loop; the start mesh gets Gaussian noise of ``--noise`` m (seed
        ``--noise-seed``), to measure how far a chained run moves from so small a change.
        ``--perturb`` does the same with any other variant (draws of a variant).
    kp_seen: a detection is also dropped where frame t's cloud sees no vertex of its region on
        Y_{t-1}. Measured 2026-12-17 (Ours; stored start, seeds 1 and 2 of ``--perturb``; m):
        flip-0 0.0093 / 0.0084 / 0.0114 (Ours 0.0110 / 0.0123 / 0.0114, w/o KP 0.0096 / 0.0098 /
        0.0104), ring_lift-0 0.0139 / 0.0122 / 0.0167 (0.0161 / 0.0170 / 0.0122; w/o KP 0.0134 /
        0.0167 / 0.0142), fold-0 0.0552 / 0.0905 / 0.0431 (0.0488 / 0.0881 / 0.0702; w/o KP
        0.0878 / 0.0546 / 0.0546), knot-2 0.0276 (0.0281), knot-0 unchanged. Adopted as
        ``Switches.gate_unseen`` and removed here.
    hand_rows: the hand holds whole rows: every vertex of a row holding a held vertex is held too
        and moves as the held vertex nearest it (``--fill-gap N``: also the rows between two held
        rows at most N apart, and those to an end of the tie at most N rows away). ``grasp_rows``'
        reason: free vertices between pinned ones of a row crease when the grasp moves.
        ``--hand-first`` (with any variant): no key region or match control takes a held vertex.
        ``--guard-pairs`` (any variant): logs each guarded frame's new intersecting face pairs.
        Measured 2026-12-20 (Ours, knot-2, one start, m): loop 0.0185, hand_rows 0.0234 (tip lost
        at 26), hand_rows --hand-first 0.0203 (tip kept to 31, 1.2-1.5 cm, lost when let go at
        32); but fold-0 0.0216 -> 0.0398, ring_lift-0 0.0143 -> 0.0210 (stored starts). Not
        adopted (docs/real2sim.md, step 6).
    (hand_stray, measured 2026-12-20 and removed: a hand cluster of fewer than
        ``hand.min_points`` points takes the label of the nearest real hand. Ours, stored starts,
        stored -> variant, m: knot-2 0.0295 -> 0.0212, flip-0 0.0091 -> 0.0080, ring_lift-0
        0.0143 -> 0.0140, fold-0 0.0216 -> 0.0337 (inside its draw band, 0.0216-0.0715). Adopted
        as ``HandMotion.hands(gap, min_points)``.)
    ``--hand-fate`` (any variant) logs, for every fit, the hands, the held vertices and what
        became of them (key region, a dropped key region, control, dropped by the stretch check,
        in ``cloud_drop``, free): it found the two-cluster shear at knot-2 frame 26.
    (cloud_vote and cloud_greedy, measured 2026-12-20 and removed: the cloud controls, at their
        nearest vertices, vote against the matches that cannot reach them; cloud_vote dropped a
        match two of them outvote before the stretch check, cloud_greedy let them take part in
        it (a cloud control goes first on a tie and is retargeted, never dropped). Ours, knot
        chained knot-1 -> 5, seeds 0-2, m: pipeline 0.0375 / 0.0416 / 0.0393, cloud_vote
        0.0402 / 0.0372 / 0.0328, cloud_greedy 0.0289 / 0.0414 / 0.0328. Adopted as
        ``hfm.cloud_vote`` (cloud_greedy). ``--cloud-log`` (any variant) logs which material each
        cloud control pulls against the truth's at its point and which kept controls blocked
        its nearest vertex: it found the knot's wide blade sliding at knot-1 frame 10.)
    (retarget_near, measured 2026-12-20 and removed: a cloud control the stretch check blocks is
        retargeted only to vertices within ``--retarget-radius`` (rest, m) of its nearest vertex,
        not another strand of a crossing (ring_lift-0 frame 4 jumped from u 0.46 to u 0.87).
        Ours, seeds 0-2 (0 the stored start of 2f86ec1), m (Gauss %): pipeline -> radius 0.4:
        ring_lift-0 0.0144 (29) / 0.0111 (100) / 0.0196 (86) -> 0.0140 (100) / 0.0101 (100) /
        0.0188 (43); fold-0 0.0217 / 0.0757 / 0.0659 -> 0.0219 / 0.0385 / 0.0617; flip-0 equal;
        knot chained knot-1 -> 5 0.0289 / 0.0414 / 0.0328 -> 0.0319 / 0.0408 / 0.0320. Radius 0.2
        broke the fold (0.0598). Adopted as ``hfm.retarget_radius`` 0.4.)
    regions_back: a key region the stretch check drops gives its cloth back: the frame is fitted
        again without that detection, so matches, cloud and hand controls may take its vertices
        (hfm_step excludes a proposed region's vertices from them before the check). Measured
        2026-12-21 (Ours, seeds 0-2 of ``draws.py --chain``, 0 the stored start of 2f86ec1, m,
        Gauss %; the pipeline 6f7992f in brackets): ring_lift-0 0.0131 (100) / 0.0105 (100) /
        0.0184 (57) [0.0140 (100) / 0.0101 (100) / 0.0188 (43)], knot chained knot-1 -> 5
        0.0313 / 0.0407 / 0.0320 [0.0319 / 0.0408 / 0.0320], flip-0 and fold-0 (s0) equal.
        Sound but worth 0.2-0.3 mm on the means: not adopted alone; a candidate to go with the
        next hfm.py change (it costs a 67-min repro).
    hand_median: each hand moves its held cloth by the component-wise median of its points' flow
        steps instead of their mean (``hand.motion: hand``; scripts/prototypes/hand_step_estimators.py
        found the median nearer the true step: knot 90th percentile 4.5 against 11.1 mm).
    oracle_hand: every hand point the flow kept moves by the true step of its nearest demo hand
        (``metadata.hands``), and the hands are labelled by that hand: an upper bound for a
        better hand tracker on the same points. Measured 2026-12-21 (Ours, knot-4, stored start
        of 2f86ec1, m): 0.0476 -> 0.0456 (last frame 0.0688 -> 0.0548, Gauss 22 -> 43 %); the
        tip follows to frame 66 and is lost at 67, where the pulling hand has 2 points left.
    oracle_hidden: as oracle_hand, and a true hand with fewer than ``--hidden-points`` (20) flow
        points within 8 cm (x-y) gets a 3 x 3 x 3 grid of points 2 cm apart standing on its grasp,
        moved by its true step: the hidden pulling hand of knot frames 66-69 given, an upper bound
        for a motion prior. Measured 2026-12-21 (Ours, knot-4, stored start of 87d8883, m):
        0.0551 -> 0.0743 (oracle_hand 0.0701); the tip is lost at frame 57, before the hand hides.
    (hand_seen_near, measured 2026-12-21 and removed: a vertex within 3 cm of a hand point moves
        by that hand's mean step even when the cloud sees it (a match still takes it first);
        ``--seen-rest R``: only those within R m (rest) of a vertex the hand already holds. Ours,
        stored starts of 87d8883, m: any seen vertex: knot-4 0.0551 -> 0.0529, ring_lift-0
        0.0140 -> 0.0109, fold-0 0.0219 -> 0.0648; --seen-rest 0.03: knot-4 0.0466, fold-0
        0.0591. Draws: docs/real2sim.md. In the pipeline as ``hand.seen_rest`` (off): replay it
        with ``--set hand.seen_rest=0.03``.)
    ``--hand-wins`` (any variant): a match whose target stretches the cloth against a hand
        control's is dropped before the stretch check. knot-4 from the stored start: 0.0551 ->
        0.0551 (the guard still drops the hand at frame 57), with oracle_hand 0.0701 -> 0.0884.
    no_gate_unseen: the method with ``Switches.gate_unseen`` off (the pipeline before 2026-12-17).
    oracle_keypoints: the detector returns the true keypoint poses of frame t (``--oracle-seen``:
        only those within 1 cm of a cloud point, the rest NaN): an upper bound for the detector.
        ``--oracle-kp`` does the same with any other variant. Measured 2026-12-21 (Ours, knot-4,
        stored start, m): stored 0.0564; gated 0.0503, ``--no-gate`` 0.0497, ``--oracle-seen
        --no-gate`` 0.0482, with ``--switch use_hand=false`` **0.0286** (docs/real2sim.md, "What
        limits knot-4").
    oracle_grasp: the hand term holds the demo's own grasps (the vertices whose true position at
        t-1 lies within ``--grasp-radius`` of a true hand) and moves them by the true hand's step,
        every frame; the detector and everything else as the pipeline. knot-4: **0.0302** m;
        fold-0 0.0618 (stored 0.0339: the topology guard drops the hand's controls at 6 frames).
        ``--oracle-set`` (with any variant): the demo's grasps moved by the measured hand motion
        (knot-4 0.0536), and logs the measured step's error against the true hand's.
        ``--oracle-grasp`` does oracle_grasp with any other variant (``oracle_matches``: the knot
        chained 0.0174 m); ``--grasp-absolute`` takes the held cloth to its true place at t
        instead of moving it by the step (knot-4 with oracle matches 0.0308 -> 0.0217).
    hold_fixed: a hand keeps the cloth it first took (no growth, no letting go of cloth seen
        again) while it is in view. knot-4 0.0606 m.
    ``--no-gate`` / ``--no-guard`` / ``--switch NAME=BOOL`` (any variant): the method with
        ``Switches.gate_keypoints`` off / ``keep_topology`` off / any switch set.
        ``--kp-over-hand``: a hand control whose target stretches the cloth against a key
        region's is dropped before the stretch check (knot-4, true poses: 0.0470; detector 0.0558).
    oracle_tip1: after the first frame's fit, the tip (u >= ``--tip-u``) is put where the truth
        has it: does the fold's lag start at frame 1? Measured 2026-12-17 (Ours, fold-0, stored
        start and seeds 1-3 of ``--perturb``): 0.0795 / 0.0855 / 0.1056 / 0.0803 m against
        0.0488 / 0.0881 / 0.0702 / 0.0813 without: no. The hand then holds u 0.96-1.0 from frame
        2, yet the carried tip is 3.5-5 cm behind the truth in frames 2-7 and is lost at 7-9 in
        some draws.
        Again 2026-12-22 (session 41, Ours, fold-0, stored start of ffc8f8c): 0.0201 -> 0.0178 m
        (last frame 0.0330 -> 0.0270); the tip is put right at frame 1 and is 5.3 cm off again at
        frame 2 (the hand holds only u 0.96-0.97 then: the end under the gripper hangs from it).
        ``oracle_grasp`` the same day: 0.0243 (the tip 6.7 cm off from frame 1 throughout: at
        frame 1 no hand was in view at frame 0, so no grasp moves anything).
    hidden_rigid: cloth of the fit that frame t's hand pixels hide (depth ``--margin`` in front
        of it), that the cloud of t does not see and the hand does not hold, follows the rigid
        motion (Kabsch, Y_{t-1} -> the first fit) of the seen cloth within ``--rigid-radius``
        (rest) of it; the frame is refitted with it pinned there. Measured 2026-12-22 (Ours,
        fold-0, stored start): 0.0201 -> **0.0446** m. Frames 1-2 have no such cloth (the
        drooped end is not behind the hand's pixels); at frames 6-8 the hanging part under the
        hand (u 0.77-1.0; the hand holds 4 vertices) is taken, moved rigidly with its seen
        neighbours, and the tip is 12 cm off by frame 8 (6 cm before); later the cloth lying
        under the sweeping hand (u 0.0-0.7) is taken. Not adopted.
    held_hidden, held_free_vote, held_hidden_grown, held_hidden_far: held vertices where frame t-1's
        depth lies more than ``--margin`` behind them (free space: the camera sees past them, so
        the hand cannot be hiding them) are let go (held_hidden); kept but allowed to lose the
        stretch vote to cloud controls (held_free_vote); let go except the first grasp
        (held_hidden_grown); let go only if farther than hold_radius from every hand point
        (held_hidden_far). Why: at knot-2 frames 25-31 the error (6-12 cm) is at u 0.7-0.9, the
        strand lying on the table in plain view; the cloud controls that would pull it right are
        dropped by the stretch check against held controls at u 0.88 that are 8.7 cm off (held
        because unseen, then grown). Measured 2026-12-22 (session 41, Ours, stored start, margin
        0.02; knot-2 / fold-0 m): baseline 0.0165 / 0.0201; held_hidden 0.0116 (Gauss 86 %) /
        0.0592; held_free_vote 0.0226 / 0.0553; held_hidden_grown 0.0154 (Gauss 100 %) / 0.0592;
        held_hidden_far 0.0130 (Gauss 100 %, last frame 0.0229 -> 0.0126) / 0.0246 (the fold's
        carried tip vertices are themselves in free space and > 3 cm from the hand at frames 5, 8).
        held_hidden_far is ``--set hand.free_margin=M`` in the library (session 42); the variant
        stays for its log of each let-go (distance to the hand) and ``--free-distance``; run it
        with ``--set hand.free_margin=null`` or the library lets go first and nothing is logged.
    kp_agree: where a match takes a keypoint's region, the detection is kept whole if it lies
        within ``--agree`` m of where the region's matches take the key vertex (their median
        displacement); else dropped, as the pipeline's gate does. Measured 2026-12-17 (Ours,
        knot-2, stored start, m): stored 0.0224; --agree 0.01 0.0272, 0.03 0.0353, 1.0 (no match
        gate at all) 0.0305 (Gauss 43 % against 100 %).
    kp_frame: where a match takes a keypoint's region, the detection's frame is kept and its
        position replaced by where the matches take the key vertex. Measured 2026-12-17 (Ours,
        stored starts, m): knot-2 0.0224 -> 0.0266, flip-0 0.0096 -> 0.0100, ring_lift-0 0.0158 ->
        0.0146. Neither adopted: the match gate stays (docs/real2sim.md).
    model_flow: the matches come from the estimate, not frame t-1: Y_{t-1} rendered with the
        colours earlier fits saw (model_flow.py), flow from that render to frame t
        (``--model-mode fill``: frame-to-frame matches for the vertices the model's miss;
        ``only``). Results in model_flow.py's docstring: not adopted.
    relax: after each fit, every pin let go and ``--relax-steps`` more simulator steps. Measured
        2026-12-17 with 10 (Ours, stored starts, m): knot-2 0.0224 -> 0.0229 (last frame 0.0417
        -> 0.0263), ring_lift-0 0.0158 -> 0.0151. Not adopted (the lifted cloth sags).
    strain_log: no change; logs the 99th-percentile edge strain of each fit and the kinds of
        vertex (hand, cloud, match, free) at the five most stretched edges. 2026-12-17, ring_lift-0:
        from frame 3 the worst edges join two *hand-held* vertices (6.82x rest, frames 7-14).
    hand_rigid: each hand (its points clustered, 5 cm single linkage) moves the held vertices
        nearest it by one rigid motion (Kabsch; ``--max-turn 0``: its mean translation only;
        ``--near-only``: fitted to its points near the held cloth). Measured 2026-12-17 (Ours;
        stored start / --perturb seeds 1, 2; m): translation only ring_lift-0 0.0115 / 0.0107 /
        0.0111 (pipeline 0.0158 / 0.0143 / 0.0164), fold-0 0.0639 / 0.0773 / 0.0740 (0.0904 /
        0.0752 / 0.0731), knot-2 0.0245 / 0.0268 / 0.0277 (0.0224 / 0.0261 / 0.0219), flip-0
        0.0099 (0.0096 / 0.0097); with the turn (max 0.5 rad) ring_lift-0 0.0120, knot-2 0.0285;
        near-only with the turn ring_lift-0 0.0146, knot-2 0.0217, fold-0 0.0930; near-only
        translation ring_lift-0 0.0151, knot-2 0.0242, fold-0 0.0694, flip-0 0.0121. Translation
        only adopted as ``hand.motion: hand`` (166a1e3); with it this variant and --max-turn 0
        reproduce the pipeline (ring_lift-0 0.0115). Those turns were fitted to every 5 cm cluster,
        lone points too (a 1-2 point cluster took its own translation, shearing the held cloth:
        ``hand_stray``); since 2026-12-20 the variant uses the pipeline's hands (``--raw-hands``:
        the old clusters); measured so 2026-12-20 on flip-0 only (stored start): 0.0086 against the pipeline's 0.0080. ``--ransac 0.01`` (each hand's turn by
        Open3D's correspondence RANSAC, then Kabsch on its inliers), measured 2026-12-18 (Ours,
        9fc353f's stored starts, stored -> variant, m): knot-2 0.0245 -> 0.0229, fold-0 0.0639 ->
        0.0606, ring_lift-0 0.0115 -> 0.0118, flip-0 0.0099 -> 0.0107: two up, two down, inside
        the perturbation spread; not adopted.
    kp_through: the pipeline's gate, except that a detection whose region frame t's cloud does
        not see on Y_{t-1} is kept when frame t's depth lies more than ``--margin`` behind at least
        ``--share`` of the region's vertices (the camera sees past where the estimate has the
        cloth: the estimate is wrong there, the cloth is not hidden) and the detection lies within
        ``hand.seen_distance`` of the cloud and no vertex of the region is held by the hand (the
        hand term carries held cloth; a detection there is the net's guess). Why (2026-12-18, session 25, stored Ours of the knot):
        keypoint 3's detections are 0.9-2.2 cm off in frames 20-35 while the estimate's keypoint 3
        drifts to 9-14 cm, and ``gate_unseen`` drops them at 20-21 (the estimate's region is
        seen through), then ``keypoint_max_jump`` from 29. Measured (Ours; stored start, then
        ``--perturb`` seeds 1 and 2; pipeline -> variant, m): knot-2 0.0244 / 0.0291 / 0.0307 ->
        0.0237 / 0.0278 / 0.0295; knot-3 0.0515 -> 0.0514, knot-4 0.0721 -> 0.0721 (stored starts).
        Without the "none held" condition knot-2 0.0273. Not adopted (docs/real2sim.md).
    kp_through_all: as kp_through, and such a detection (seen-through region, on the cloud, not
        held) also skips the match gate and ``keypoint_max_jump``: the estimate is what is wrong.
        Measured 2026-12-18 (Ours, knot-2, stored start / --perturb 1 / 2, m): 0.0253 / 0.0260 /
        0.0232 (pipeline 0.0244 / 0.0291 / 0.0307); chained through knot-3 and knot-4 (--save,
        --start) the stored-start draw loses (frames 13-74 0.0521 against 0.0500), seed 2 gains
        (0.0501 against 0.0572), seed 1 gains (0.0518 against 0.0529); seed 3 (2026-12-18,
        session 26) loses (0.0283 / 0.0685 / 0.0674 against 0.0248 / 0.0604 / 0.0691 over knot-2..4,
        frame-weighted 0.0545 against 0.0516): 2 of 4 draws, mean -0.8 mm. Not adopted.
    (inextensible, measured 2026-12-18 and removed: the controls whose targets would stretch the
        tie are dropped, and a cloud control takes the nearest vertex that can reach its point;
        adopted as ``hfm.max_strain`` / ``strain_tol``, so the pipeline now does it and
        ``--set max_strain=null`` gives the loop before. Its other forms, measured: every cloud
        control checked and dropped like the rest (fold-0 0.0667 -> 0.1282 m: the lifted half
        left behind), cloud controls not checked at all (knot-3 chained 0.0501 / 0.0552 against
        0.0208 / 0.0217 checked), a retarget with no distance limit (knot-3 0.0541), and 10
        free steps after the fit (``relax``, knot chained 0.0391 against 0.0328); docs/real2sim.md.)
    hand_knn: a held vertex with no hand point within motion_radius follows its ``--knn``
        nearest hand points, not the whole hand's median. 2026-12-17: ring_lift-0 0.0161, knot-2
        0.0222 (pipeline then 0.0158 / 0.0224): the fallback was not the stretch's cause.
    visible_vertices (with ``--set visible_layer=true``): a match point takes the nearest vertex
        of Y_{t-1} the camera sees (no face more than ``--vis-tol`` in front of it on the ray),
        not the pipeline's corner of the face its ray hits. 2026-12-21, Ours, stored starts, m:
        ring_lift-0 0.0211, fold-0 0.0453 (visible_layer 0.0183 / 0.0199, off 0.0140 / 0.0219).
    (visible_matches, 2026-12-21, removed: adopted as ``hfm.visible_layer``, off; it reproduces
        the variant exactly (fold-0 0.0199). Its fallback to the nearest vertex for a match whose
        ray hits no face near it: fold-0 0.0717. seen_unmatched, removed: ``hand.seen_rest`` only
        for seen cloth with no matched vertex within --unmatched-radius: fold-0 0.0369 (0 m) /
        0.0240 (0.02 m) against 0.0591; it dropped 4-5 vertices at frame 3 and none after:
        the seen cloth by the hand has no matches anyway; docs/real2sim.md.)
    (hold_connected, 2026-12-21, removed: adopted as ``hand.grow_rest``, off; ``--set
        hand.grow_rest=0.1`` gives it. cloud_explained, removed: a cloud point within
        cloud_distance of a matched or held vertex's target pulls no free vertex; ring_lift-0
        0.0142 (visible_layer off) / 0.0272 (on): not what drags its tail; docs/real2sim.md.)
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
from pathlib import Path
from unittest.mock import patch

import numpy as np


def logger(path: Path | None):
    """``log(msg)``: print, and append to ``path`` if given."""
    def log(msg: str) -> None:
        print(msg, flush=True)
        if path:
            with open(path, "a") as fh:
                fh.write(msg + "\n")
    return log


def override(params, settings: list[str]):
    """``params`` (the segment's HFM settings) with ``--set`` values: ``KEY=VALUE`` (YAML), a dotted
    key setting a nested one (``hand.seen_rest=0.03``)."""
    import yaml

    from tiebot.config import _deep_merge

    for kv in settings:
        key, value = kv.split("=", 1)
        *path, leaf = key.split(".")
        update = {leaf: yaml.safe_load(value)}
        for k in reversed(path):
            update = {k: update}
        params = params.model_validate(_deep_merge(params.model_dump(), update))
    return params


def segment_start(key: str, method: str, start: Path | None = None, settings: list[str] = ()) -> dict:
    """What a replay of segment ``key`` for ``method`` starts from, as Table 2's run did: the
    config, template, truth, the segment's inputs, and the previous segment's last mesh and grasp
    and its detector (``detector``, a checkpoint path); with ``start``, a ``--save`` folder of a
    replay of the previous segment, its last mesh, grasp and detector instead. ``settings``
    (``--set``) change the HFM settings, the hand's motion among the inputs included."""
    from tiebot.cloth.template import load_template
    from tiebot.config import load
    from tiebot.eval.truth import demo_template
    from tiebot.io.recording import read_recording
    from tiebot.stages.mesh_sequence import _inputs, _load_mesh, hfm_params

    cfg = load(os.environ.get("TIEBOT_REPLAY_PARAMS", "params.yaml"))  # another params file: e.g. other material settings
    spec = cfg.mesh_sequence.segments[key]
    case_dir = Path("data/mesh") / spec.case
    tpl = load_template(case_dir / "align" / "template.ply")
    truth = read_recording(f"data/demo/{spec.case}.mcap")
    params = override(hfm_params(cfg, key), list(settings))
    seg, _, frames = _inputs(cfg, key, Path("data/segment"), Path("data/match"), hand_params=params.hand)
    prev_dir = case_dir / ("align" if spec.index == 0 else f"{spec.prev}/{method}")
    if start is not None:  # a chained replay: no stored run of the previous segment needed
        return {"cfg": cfg, "spec": spec, "params": params, "tpl": tpl, "truth": truth, "ttpl": demo_template(cfg, truth),
                "seg": seg, "frames": frames, "start": np.load(start / "last.npy"), "held": json.loads((start / "held.json").read_text()),
                "detector": start / "detector.pt"}
    return {"cfg": cfg, "spec": spec, "params": params, "tpl": tpl, "truth": truth, "ttpl": demo_template(cfg, truth),
            "seg": seg, "frames": frames,
            "start": _load_mesh(prev_dir / ("initial.ply" if spec.index == 0 else "last.ply"), tpl),
            "held": json.loads((prev_dir / "held.json").read_text()) if spec.index else [],
            "detector": Path("models/keypoints/initial.pt") if spec.index == 0 else prev_dir / "detector.pt"}


def stored_errors(case: str, frames):
    """Table 2's per-frame errors (m) of every method on ``frames`` of ``case`` (frame x method)."""
    import pandas as pd

    old = pd.read_csv("reports/table2/frames.csv")
    return old[old.case == case].pivot(index="frame", columns="method", values="error_m").loc[frames]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("key")
    ap.add_argument("--method", default="ours")
    ap.add_argument("--variant", default="")
    ap.add_argument("--hidden-points", type=int, default=20, help="oracle_hidden: a true hand with fewer flow points than this within 8 cm is given")
    ap.add_argument("--log", type=Path, default=None)
    ap.add_argument("--start", type=Path, default=None, help="start from this --save folder, not the stored run")
    ap.add_argument("--save", type=Path, default=None, help="write the last mesh and grasp here (last.npy, held.json), every fit (positions.npz) and frames.csv")
    ap.add_argument("--noise", type=float, default=1e-4)
    ap.add_argument("--perturb", action="store_true", help="perturb the start as variant perturb does, with any variant")
    ap.add_argument("--tip-u", type=float, default=0.955, help="oracle_tip1: vertices with u at least this are the tip")
    ap.add_argument("--noise-seed", type=int, default=1)
    ap.add_argument("--margin", type=float, default=0.01)
    ap.add_argument("--hidden-margin", default="params", help="override mesh_sequence.hfm.hand.hidden_margin (m, or 'null')")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a mesh_sequence.hfm setting, e.g. max_controls=80 or hand.seen_rest=0.03 (YAML value)")
    ap.add_argument("--weight", type=float, default=0.5, help="kp_blend: the share of the way to a detection a key region moves")
    ap.add_argument("--share", type=float, default=0.3)
    ap.add_argument("--atlas-grow", action="store_true", help="model_flow: cells first seen after frame 0 are painted from the fits")
    ap.add_argument("--max-turn", type=float, default=0.5, help="hand_rigid: rad; a larger turn of a hand between frames is taken as none")
    ap.add_argument("--ransac", type=float, default=0.0, help="hand_rigid: m; > 0 fits each hand's motion by RANSAC (Open3D) with this inlier distance")
    ap.add_argument("--raw-hands", action="store_true", help="hand_rigid: every 5 cm cluster is a hand, a lone point too (before 2026-12-20)")
    ap.add_argument("--near-only", action="store_true", help="hand_rigid: fit each hand's motion to its points within motion_radius of a held vertex")
    ap.add_argument("--knn", type=int, default=10, help="hand_knn: hand points a far held vertex follows")
    ap.add_argument("--relax-steps", type=int, default=10, help="relax: simulator steps after every pin is let go")
    ap.add_argument("--model-mode", default="fill", help="model_flow: fill (the model's matches, frame-to-frame ones elsewhere) or only")
    ap.add_argument("--agree", type=float, default=0.01, help="kp_agree: m between a detection and where the matches take its key vertex")
    ap.add_argument("--hand-first", action="store_true", help="with any variant: no key region or match control takes a vertex the hand holds")
    ap.add_argument("--cloud-log", action="store_true", help="with any variant: log the material each cloud control pulls against the truth's at its point")
    ap.add_argument("--hand-fate", action="store_true", help="with any variant: log what becomes of the held vertices in each fit (key region, control, dropped, free)")
    ap.add_argument("--hand-wins", action="store_true", help="with any variant: a match whose target stretches the cloth against a hand control's (or a match on held cloth) is dropped before the stretch check")
    ap.add_argument("--guard-pairs", action="store_true", help="with any variant: log the new intersecting triangle pairs of each guarded frame (u, held corners of each)")
    ap.add_argument("--vis-tol", type=float, default=0.001, help="visible_vertices: m; a face this much nearer the camera than a vertex hides it")
    ap.add_argument("--fill-gap", type=int, default=0, help="hand_rows: also fill rows between held rows this many apart, and to an end this near")
    ap.add_argument("--no-gate", action="store_true", help="with any variant: the method with Switches.gate_keypoints off (keypoints also where matches take their region)")
    ap.add_argument("--no-guard", action="store_true", help="with any variant: the method with Switches.keep_topology off (no topology guard)")
    ap.add_argument("--switch", action="append", default=[], metavar="NAME=BOOL", help="with any variant: set one of the method's hfm.Switches, e.g. use_hand=false")
    ap.add_argument("--kp-over-hand", action="store_true", help="with any variant: a hand control whose target stretches the cloth against a key region's is dropped (the key region wins)")
    ap.add_argument("--grasp-radius", type=float, default=0.03, help="oracle_grasp: m from a true hand at which a vertex's true position is held")
    ap.add_argument("--grasp-absolute", action="store_true", help="oracle_grasp: the held vertices' targets are their true positions at t (not Y_{t-1} + the true step)")
    ap.add_argument("--oracle-grasp", action="store_true", help="with any variant: as variant oracle_grasp")
    ap.add_argument("--oracle-kp", action="store_true", help="with any variant: as variant oracle_keypoints")
    ap.add_argument("--oracle-set", action="store_true", help="with any variant: the hand holds the demo's own grasp (as oracle_grasp), moved by the measured hand motion")
    ap.add_argument("--oracle-seen", action="store_true", help="oracle_keypoints: only the keypoints the cloud sees (within 1 cm), the others NaN")
    ap.add_argument("--free-distance", type=float, default=None, help="held_hidden_far: let go only free-space held vertices at least this far (m) from every hand point (default hold_radius)")
    ap.add_argument("--rigid-radius", type=float, default=0.05, help="hidden_rigid: rest radius (m) of the seen neighbourhood whose rigid motion the hidden cloth follows")
    ap.add_argument("--side-ratio", type=float, default=0.5, help="cloud_side: a point's side is the chroma at most this share as far as the other's")
    a = ap.parse_args()
    fs = {"frame": None, "drops": [], "side_pulls": []}  # free_space: the frame being fitted, and what it dropped

    import pandas as pd

    from tiebot.cloth.material import transfer
    from tiebot.cloth.sim import ClothSim
    from tiebot.eval.mesh_error import same_crossings, vertex_error
    from tiebot.nets.keypoint_train import load_checkpoint
    from tiebot.perception.keypoints import KeypointDetector
    from tiebot.config import load as load_cfg
    from tiebot.real2sim import hfm

    def drop_before_check(losers, log_key):
        """Patch ``hfm._inextensible``: the controls ``losers(tpl, regions, goals, verts, targets,
        voters)`` names (indices among the first ``checked``) are dropped before the greedy
        stretch check, which then runs on the rest; the output is re-expanded to the input."""
        inext = hfm._inextensible

        def _inextensible(tpl_, prev_, regions, centres, goals, verts, targets, checked, params_, cloud_drop=(), voters=None):
            verts = np.asarray(verts, np.int64)
            targets = np.reshape(np.asarray(targets, np.float64), (-1, 3))
            lose = np.zeros(0, np.int64)
            if voters is not None and params_.max_strain is not None:
                lose = np.asarray(losers(tpl_, params_, regions, goals, verts, targets, np.asarray(voters, bool)), np.int64)
                fs.setdefault(log_key, []).append((fs["frame"].index if fs["frame"] is not None else -1, len(lose),
                                                   int((~np.asarray(voters, bool)).sum())))
            if not len(lose):
                return inext(tpl_, prev_, regions, centres, goals, verts, targets, checked, params_, cloud_drop, voters)
            stay = np.setdiff1d(np.arange(len(verts)), lose)
            out = inext(tpl_, prev_, regions, centres, goals, verts[stay], targets[stay], checked - len(lose), params_,
                        cloud_drop, np.asarray(voters, bool)[np.setdiff1d(np.arange(checked), lose)])
            verts_out, keep = verts.copy(), np.zeros(len(verts), bool)
            verts_out[stay], keep[stay] = out[3], out[5]
            return out[0], out[1], out[2], verts_out, targets, keep

        hfm._inextensible = _inextensible

    def stretching(rest_a, targets_a, rest_b, targets_b, params_):
        """(A,) which of ``a`` stretch the cloth against any of ``b``."""
        if not len(rest_a) or not len(rest_b):
            return np.zeros(len(rest_a), bool)
        return (hfm.stretch_excess(rest_a, targets_a, rest_b, targets_b, params_.max_strain, params_.strain_tol) > 0).any(axis=1)

    if a.hand_wins:
        def matches_lose(tpl_, params_, regions, goals, verts, targets, voters):
            """Matches lose to the hand before the greedy check: a carried part's neighbours lag
            (the flow loses fast cloth), and the check dropped the hand's controls against them
            (knot-4 frame 57: 3 of 33 held, the tip folded at u 0.93-0.96)."""
            v, h = np.nonzero(voters)[0], np.nonzero(~voters)[0]
            return v[stretching(tpl_.vertices[verts[v]], targets[v], tpl_.vertices[verts[h]], targets[h], params_)]

        drop_before_check(matches_lose, "hand_wins")
    if a.variant == "guard_keeps_hand":
        step = hfm.hfm_step

        def hfm_step(sim, tpl, previous, matches, keypoints, switches, params, cloud=None, samples=None, cloud_drop=(), hand=None):
            if hand is not None and len(cloud_drop):
                cloud_drop = np.setdiff1d(np.asarray(cloud_drop, np.int64), np.asarray(hand[0], np.int64))
            return step(sim, tpl, previous, matches, keypoints, switches, params, cloud, samples, cloud_drop, hand)

        hfm.hfm_step = hfm_step
        replace = hfm.replace

        def keep_hand(sw, **kw):  # the guard's "cloud dropped" fallback: keep the hand on
            kw.pop("use_hand", None)
            return replace(sw, **kw)

        hfm.replace = keep_hand
    elif a.variant in ("hand_near_only", "hand_unseen_release", "hand_far_release"):
        from scipy.spatial import cKDTree

        grasp = hfm.hand_grasp

        def hand_grasp(mesh, motion, held, params, rest=None):
            held, targets = grasp(mesh, motion, held, params, rest)
            if not len(held):
                return held, targets
            if not motion.seen:
                return (held, targets) if a.variant == "hand_far_release" else (held[:0], targets[:0])
            if a.variant == "hand_unseen_release":
                return held, targets
            near = cKDTree(motion.start).query(mesh[held])[0] < params.motion_radius
            return held[near], targets[near]

        hfm.hand_grasp = hand_grasp
    elif a.variant == "hand_new_grasps":
        from scipy.spatial import cKDTree

        grasp = hfm.hand_grasp
        state = {"seen": None}

        def hand_grasp(mesh, motion, held, params, rest=None):
            held = np.asarray(held, np.int64)
            seen = cKDTree(motion.cloth).query(mesh)[0] <= params.seen_distance if len(motion.cloth) else np.zeros(len(mesh), bool)
            new, targets = grasp(mesh, motion, held, params, rest)
            if state["seen"] is not None:
                keep = np.isin(new, held) | state["seen"][new]
                new, targets = new[keep], targets[keep]
            state["seen"] = seen
            return new, targets

        hfm.hand_grasp = hand_grasp
    elif a.variant == "visible_vertices":
        # With --set visible_layer=true: a match point takes the nearest vertex of Y_{t-1} that the
        # camera sees (nothing on the ray from the camera to it nearer than --vis-tol in front of it),
        # within match_radius; none: dropped. (The pipeline's rule wants the ray through the point to
        # hit a face within match_radius of it: ring_lift-0 0.0140 -> 0.0183.)
        from scipy.spatial import cKDTree

        from tiebot.render.ground_truth import cast_first_hits

        def visible_layer(mesh, faces, matches, eye, radius):
            if matches is None or len(matches) == 0:
                return matches
            ray = mesh - eye
            dist = np.linalg.norm(ray, axis=1)
            face, bary = cast_first_hits(mesh, faces, np.c_[np.broadcast_to(eye, mesh.shape), ray / dist[:, None]])
            hit = np.einsum("nk,nkd->nd", bary, mesh[np.asarray(faces, np.int64)[np.maximum(face, 0)]])
            vis = np.nonzero((face < 0) | (np.linalg.norm(hit - eye, axis=1) >= dist - a.vis_tol))[0]
            p0 = matches[:, 4:7].astype(np.float64)
            d, k = cKDTree(mesh[vis]).query(p0)
            ok = d < radius
            out = np.array(matches[ok], np.float64, copy=True)
            shift = mesh[vis[k[ok]]] - out[:, 4:7]
            out[:, 4:7] += shift
            out[:, 7:10] += shift
            d_all = cKDTree(mesh).query(p0)[0] < radius
            fs.setdefault("vis_log", []).append((fs["frame"].index, len(p0), len(vis), int(d_all.sum()), int(ok.sum())))
            return out

        hfm.visible_layer = visible_layer
    elif a.variant in ("free_space", "free_space_cmp"):
        step = hfm.hfm_step

        def hfm_step(sim, tpl, previous, matches, keypoints, switches, params, cloud=None, samples=None, cloud_drop=(), hand=None):
            y = step(sim, tpl, previous, matches, keypoints, switches, params, cloud, samples, cloud_drop, hand)
            if keypoints is None or y[2] == 0:
                return y
            bad = seen_through(y[0], fs["frame"])
            base = None
            if a.variant == "free_space_cmp":
                y0 = step(sim, tpl, previous, matches, None, switches, params, cloud, samples, cloud_drop, hand)
                base = seen_through(y0[0], fs["frame"])
            drop = []
            for k, kv in enumerate(tpl.keypoints):
                if not np.isfinite(keypoints[k]).all() or np.linalg.norm(keypoints[k, :3, 3] - previous[kv]) > params.keypoint_max_jump:
                    continue
                region = tpl.grasp_region(int(kv), params.keypoint_radius)
                share = bad[region].mean() - (base[region].mean() if base is not None else 0.0)
                if share > a.share:
                    drop.append((k, round(float(share), 2)))
            if not drop:
                return y
            fs["drops"].append((fs["frame"].index, drop))
            kp = np.array(keypoints, np.float64, copy=True)
            kp[[k for k, _ in drop]] = np.nan
            return step(sim, tpl, previous, matches, kp, switches, params, cloud, samples, cloud_drop, hand)

        hfm.hfm_step = hfm_step
    elif a.variant == "kp_after_hand":
        step = hfm.hfm_step

        def hfm_step(sim, tpl, previous, matches, keypoints, switches, params, cloud=None, samples=None, cloud_drop=(), hand=None):
            if keypoints is not None and switches.use_hand and hand is not None and len(hand[0]):
                kp = np.array(keypoints, np.float64, copy=True)
                drop = [k for k, kv in enumerate(tpl.keypoints) if np.isfinite(kp[k]).all()
                        and np.isin(tpl.grasp_region(int(kv), params.keypoint_radius), hand[0]).any()]
                if drop:
                    kp[drop] = np.nan
                    fs["drops"].append((fs["frame"].index, drop))
                keypoints = kp
            return step(sim, tpl, previous, matches, keypoints, switches, params, cloud, samples, cloud_drop, hand)

        hfm.hfm_step = hfm_step
    elif a.variant == "cloud_side":
        from scipy.spatial import cKDTree

        from tiebot.render.camera import frame_camera as _cam

        front_rgb = np.array(load_cfg().render.front_color) / 255
        back_rgb = np.array(load_cfg().render.back_color) / 255

        def chroma(c):
            c = np.asarray(c, np.float64).reshape(-1, 3)
            return c / np.maximum(c.sum(axis=1, keepdims=True), 1e-9)

        def side_of(colours):
            """+1 front, -1 back, 0 unsure (neither chroma clearly nearer)."""
            c = chroma(colours)
            df, db = np.linalg.norm(c - chroma(front_rgb), axis=1), np.linalg.norm(c - chroma(back_rgb), axis=1)
            return np.where(df < a.side_ratio * db, 1, np.where(db < a.side_ratio * df, -1, 0))

        def cloud_controls(mesh, cloud, faces, samples, exclude=(), count=8, distance=0.02, max_displacement=0.15):
            none = np.zeros(0, np.int64), np.zeros((0, 3))
            if count <= 0 or cloud is None or len(cloud) == 0:
                return none
            f = fs["frame"]
            eye = _cam(seg.calibration, seg.frames[f.index]).pose[:3, 3]
            surf = hfm.surface_points(mesh, faces, samples)
            tri = mesh[faces]
            fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            shows = np.where(np.einsum("nd,nd->n", fn[samples[0]], eye - surf) > 0, 1, -1)
            side = side_of(f.colours)
            d_any = cKDTree(surf).query(cloud)[0]
            far = d_any > distance
            want = np.zeros(len(cloud), np.int64)  # side the pulled vertex must show (0: any)
            for s in (1, -1):
                sel = (side == s) & ~far
                if sel.any() and (shows == s).any():
                    mis = cKDTree(surf[shows == s]).query(cloud[sel])[0] > distance
                    idx = np.nonzero(sel)[0][mis]
                    far[idx] = True
                    want[idx] = s
            fs["side_pulls"].append((f.index, int((want != 0).sum()), int(far.sum())))
            if far.sum() < 2 * count:
                return none
            import fpsample

            pts, wants = cloud[far], want[far]
            h = min(5, int(np.log2(len(pts))))
            pick = np.asarray(fpsample.bucket_fps_kdline_sampling(pts.astype(np.float32), count, h=h, start_idx=0), np.int64)
            free = np.setdiff1d(np.arange(len(mesh)), np.asarray(exclude, np.int64))
            vn = np.zeros_like(mesh)
            for k in range(3):
                np.add.at(vn, faces[:, k], fn)
            vshow = np.where(np.einsum("nd,nd->n", vn, eye - mesh) > 0, 1, -1)
            verts, targets = [], []
            for p, w in zip(pts[pick], wants[pick]):
                cand = free if w == 0 else free[vshow[free] == w]
                if not len(cand):
                    continue
                d, i = cKDTree(mesh[cand]).query(p)
                if d < max_displacement:
                    verts.append(cand[i]); targets.append(p)
            if not verts:
                return none
            verts, first = np.unique(np.array(verts, np.int64), return_index=True)
            return verts, np.array(targets)[first]

        hfm.cloud_controls = cloud_controls
    elif a.variant == "perturb":
        pass  # below, on the start mesh
    elif a.variant == "regions_back":
        step_rb, inext_rb = hfm.hfm_step, hfm._inextensible

        def hfm_step(sim, tpl, previous, matches, keypoints, switches, params, cloud=None, samples=None, cloud_drop=(), hand=None):
            """A key region the stretch check drops gives its cloth back: the frame is fitted again
            without that detection, so matches, cloud and hand controls may take its vertices."""
            seen = []

            def _inextensible(tpl_, prev_, regions, *rest, **kw):
                out = inext_rb(tpl_, prev_, regions, *rest, **kw)
                kv = lambda r: int(np.intersect1d(r, tpl_.keypoints)[0])
                kept = {kv(r) for r in out[0]}
                seen.append([int(np.nonzero(tpl_.keypoints == kv(r))[0][0]) for r in regions if kv(r) not in kept])
                return out

            with patch.object(hfm, "_inextensible", _inextensible):
                out = step_rb(sim, tpl, previous, matches, keypoints, switches, params, cloud, samples, cloud_drop, hand)
            if not seen or not seen[-1]:
                return out
            kp = np.array(keypoints, np.float64, copy=True)
            kp[seen[-1]] = np.nan
            fs.setdefault("drops", []).append((fs["frame"].index, seen[-1]))
            return step_rb(sim, tpl, previous, matches, kp, switches, params, cloud, samples, cloud_drop, hand)

        hfm.hfm_step = hfm_step
    elif a.variant in ("oracle_matches", "oracle_tip1", "model_flow", "oracle_hand", "oracle_hidden", "oracle_keypoints", "oracle_grasp", "hold_fixed",
                       "hand_median"):
        pass  # below, on the frames / the first frame's fit
    elif a.variant in ("held_hidden", "held_free_vote", "held_hidden_grown", "held_hidden_far"):
        grasp_hh = hfm.hand_grasp

        def hand_grasp(mesh, motion, held, params, rest=None):
            h, t = grasp_hh(mesh, motion, held, params, rest)
            fs["free_held"] = np.zeros(0, np.int64)
            if not len(h):
                return h, t
            if not len(held):  # a new grasp: the cloth first taken
                fs["first_grasp"] = np.array(h, copy=True)
            from scipy.spatial import cKDTree as _T

            free = motion.seen_through(mesh[h], a.margin)
            gap = _T(motion.start).query(mesh[h])[0]  # each held vertex's distance to the hand, m
            if a.variant == "held_hidden_grown":  # the first grasp is kept whatever the depth says
                free &= ~np.isin(h, fs.get("first_grasp", np.zeros(0, np.int64)))
            if a.variant == "held_hidden_far":  # cloth within hold_radius of the hand is kept whatever the depth says
                free &= gap >= (params.hold_radius if a.free_distance is None else a.free_distance)
            if free.any():
                f = fs["frame"]
                fs.setdefault("free_drops", []).append((None if f is None else f.index, int(free.sum()), len(h),
                                                        round(float(fs["tpl"].uv[h[free], 0].min()), 2), round(float(fs["tpl"].uv[h[free], 0].max()), 2),
                                                        round(float(gap[free].min()), 3), round(float(gap[free].max()), 3)))
            if a.variant == "held_free_vote":  # kept, but they may lose the stretch check to the cloud controls
                fs["free_held"] = h[free]
                return h, t
            return h[~free], t[~free]

        hfm.hand_grasp = hand_grasp
        if a.variant == "held_free_vote":
            inext_fv = hfm._inextensible

            def _inextensible(tpl_, prev_, regions, centres, goals, verts, targets, checked, params_, cloud_drop=(), voters=None):
                fh = fs.get("free_held")
                if voters is not None and fh is not None and len(fh):
                    voters = np.asarray(voters, bool) | np.isin(np.asarray(verts, np.int64)[:checked], fh)
                return inext_fv(tpl_, prev_, regions, centres, goals, verts, targets, checked, params_, cloud_drop, voters)

            hfm._inextensible = _inextensible
    elif a.variant == "hidden_rigid":
        from scipy.spatial import cKDTree as _Tree

        step0 = hfm.hfm_step

        def hfm_step(sim, tpl, previous, matches, keypoints, switches, params, cloud=None, samples=None, cloud_drop=(), hand=None):
            y = step0(sim, tpl, previous, matches, keypoints, switches, params, cloud, samples, cloud_drop=cloud_drop, hand=hand)
            f = fs["frame"]
            view = fs.get("hand_view", {}).get(f.index) if f is not None else None
            if view is None or not switches.use_hand or cloud is None:
                return y
            cam, depth, mask = view
            fit = y[0]
            held = np.asarray(hand[0] if hand is not None else (), np.int64)
            uv, z = cam.project(fit)
            c, r = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
            inside = (c >= 0) & (c < cam.width) & (r >= 0) & (r < cam.height) & (z > 0)
            under = np.zeros(len(fit), bool)
            i = np.nonzero(inside)[0]
            d = depth[r[i], c[i]]
            under[i] = mask[r[i], c[i]] & np.isfinite(d) & (d < z[i] - a.margin)
            seen = _Tree(cloud).query(fit)[0] <= params.hand.seen_distance
            cand = np.nonzero(under & ~seen)[0]
            cand = np.setdiff1d(cand, np.r_[held, np.asarray(cloud_drop, np.int64)])
            if not len(cand):
                return y
            rest = tpl.vertices
            near = np.unique(np.concatenate(_Tree(rest).query_ball_point(rest[cand], a.rigid_radius)))
            nb = np.setdiff1d(near[seen[near]], cand)
            if len(nb) < 6:
                return y
            p0, p1 = previous[nb], fit[nb]
            m0, m1 = p0.mean(0), p1.mean(0)
            u_, _, vt = np.linalg.svd((p0 - m0).T @ (p1 - m1))
            dd = np.sign(np.linalg.det(vt.T @ u_.T))
            rot = vt.T @ np.diag([1.0, 1.0, dd]) @ u_.T
            targets = (previous[cand] - m0) @ rot.T + m1
            fs.setdefault("rigid", []).append((f.index, len(cand), round(float(tpl.uv[cand, 0].min()), 2), round(float(tpl.uv[cand, 0].max()), 2), len(nb)))
            hv = np.r_[held, cand].astype(np.int64)
            ht = np.r_[np.asarray(hand[1] if hand is not None else np.zeros((0, 3)), np.float64).reshape(-1, 3), targets]
            return step0(sim, tpl, previous, matches, keypoints, switches, params, cloud, samples, cloud_drop=cloud_drop, hand=(hv, ht))

        hfm.hfm_step = hfm_step
    elif a.variant == "guard_log":
        guard = hfm._guard

        def _guard(sim, tpl, prev, matches, kp, switches, params, first, base, cloud=None, samples=None, hand=None):
            pairs = hfm.self_intersections(first[0], tpl.faces)
            if len(pairs) > base:
                near = hfm._vertices_near(first[0], pairs, tpl, params.keypoint_radius)
                held = np.asarray(hand[0] if hand is not None else [], np.int64)
                hit = np.intersect1d(held, near)
                fs["drops"].append((fs["frame"].index, len(pairs) - base, len(held), len(hit),
                                    (round(float(tpl.uv[near, 0].min()), 2), round(float(tpl.uv[near, 0].max()), 2)) if len(near) else None))
            return guard(sim, tpl, prev, matches, kp, switches, params, first, base, cloud, samples, hand)

        hfm._guard = _guard
    elif a.variant == "guard_cands":
        guard, step = hfm._guard, hfm.hfm_step
        redos = []  # the fits the guard makes of the frame in hand

        def rate(fit):
            f = fs["frame"]
            gt = fs["truth"].frames[f.index].mesh_gt[0]
            d = hfm.chamfer(np.asarray(f.points, np.float64), fit[0], fs["tpl"].faces, fs["samples"])
            return (hfm.count_self_intersections(fit[0], fs["tpl"].faces), round(float(d[0]), 4), round(float(d[1]), 4),
                    round(float(vertex_error(fit[0], fs["tpl"], gt, fs["ttpl"])), 4), len(fit[3]))

        def redo(*args, **kw):
            fit = step(*args, **kw)
            redos.append(rate(fit))
            return fit

        def _guard(sim, tpl, prev, matches, kp, switches, params, first, base, cloud=None, samples=None, hand=None):
            redos.clear()
            with patch.object(hfm, "hfm_step", redo):
                out = guard(sim, tpl, prev, matches, kp, switches, params, first, base, cloud, samples, hand)
            if redos:
                fs["drops"].append((fs["frame"].index, base, rate(first), list(redos), out[2]))
            return out

        hfm._guard = _guard
    elif a.variant == "no_gate_unseen":
        from dataclasses import replace as _replace

        hfm.METHODS[a.method] = _replace(hfm.METHODS[a.method], gate_unseen=False)
    elif a.variant == "kp_blend":
        goals_of = hfm.keypoint_goals

        def keypoint_goals(mesh, tpl, poses, params, use_frames):
            regions, centres, goals = goals_of(mesh, tpl, poses, params, use_frames)
            w = a.weight
            goals = [hfm.Pose(c + w * (np.asarray(g.position) - c), None if g.rotation is None else w * np.asarray(g.rotation))
                     for c, g in zip(centres, goals)]
            return regions, centres, goals

        hfm.keypoint_goals = keypoint_goals
    elif a.variant in ("kp_agree", "kp_frame"):

        def gate_keypoints(mesh, tpl, poses, matches, params, cloud=None):
            """The pipeline's gate, except where a match takes the region: kp_agree keeps the
            detection whole if its position lies within ``--agree`` of where the region's matches
            take the key vertex; kp_frame keeps its frame and puts its position there."""
            taken, disp = hfm.matched_vertices(mesh, matches, params)
            seen = None if cloud is None else hfm.seen_vertices(mesh, cloud, params.hand.seen_distance)
            out = np.array(poses, np.float64, copy=True)
            log_row = []
            for k, kv in enumerate(tpl.keypoints):
                region = tpl.grasp_region(int(kv), params.keypoint_radius)
                if seen is not None and not seen[region].any():
                    out[k] = np.nan
                    continue
                hit = np.isin(taken, region)
                if not hit.any() or not np.isfinite(out[k]).all():
                    continue
                at = mesh[kv] + np.median(disp[hit], axis=0)  # where the matches take the key vertex
                off = float(np.linalg.norm(out[k, :3, 3] - at))
                if a.variant == "kp_agree":
                    if off > a.agree:
                        out[k] = np.nan
                else:
                    out[k, :3, 3] = at
                log_row.append((k, round(off, 3), bool(np.isfinite(out[k]).all())))
            fs["drops"].append((fs["frame"].index, log_row))
            return out

        hfm.gate_keypoints = gate_keypoints
    elif a.variant in ("kp_through", "kp_through_all"):
        from scipy.spatial import cKDTree as _Tree

        grasp_of = hfm.hand_grasp
        fs["held"] = np.zeros(0, np.int64)

        def hand_grasp(mesh, motion, held, params, rest=None):
            fs["held"], targets = grasp_of(mesh, motion, held, params, rest)
            return fs["held"], targets

        hfm.hand_grasp = hand_grasp

        def gate_keypoints(mesh, tpl, poses, matches, params, cloud=None):
            """The pipeline's gate; an unseen region seen through, none of it held by the hand,
            keeps an on-cloud detection."""
            taken = hfm.matched_vertices(mesh, matches, params)[0]
            seen = None if cloud is None else hfm.seen_vertices(mesh, cloud, params.hand.seen_distance)
            through = seen_through(mesh, fs["frame"])
            on_cloud = np.zeros(len(poses), bool)
            if cloud is not None and len(cloud):
                ok = np.isfinite(poses[:, :3, 3]).all(axis=1)
                on_cloud[ok] = _Tree(cloud).query(poses[ok, :3, 3])[0] <= params.hand.seen_distance
            out = np.array(poses, np.float64, copy=True)
            log_row = []
            fs["free"] = set()
            for k, kv in enumerate(tpl.keypoints):
                region = tpl.grasp_region(int(kv), params.keypoint_radius)
                free = through[region].mean() >= a.share and on_cloud[k] and not np.isin(region, fs["held"]).any()
                if a.variant == "kp_through_all" and free:
                    fs["free"].add(k)  # neither the match gate nor the jump limit
                    log_row.append((k, round(float(through[region].mean()), 2), True, True))
                elif np.isin(region, taken).any():
                    out[k] = np.nan
                elif seen is not None and not seen[region].any():
                    keep = free
                    log_row.append((k, round(float(through[region].mean()), 2), bool(on_cloud[k]), keep))
                    if not keep:
                        out[k] = np.nan
            fs["drops"].append((fs["frame"].index, log_row))
            return out

        hfm.gate_keypoints = gate_keypoints
        goals_of = hfm.keypoint_goals
        fs["free"] = set()

        def keypoint_goals(mesh, tpl, poses, params, use_frames):
            """kp_through_all: the kept seen-through detections skip the jump limit."""
            free = sorted(fs["free"])
            if not free:
                return goals_of(mesh, tpl, poses, params, use_frames)
            rest, only = np.array(poses, np.float64, copy=True), np.full_like(np.asarray(poses, np.float64), np.nan)
            rest[free], only[free] = np.nan, np.asarray(poses, np.float64)[free]
            r1 = goals_of(mesh, tpl, rest, params, use_frames)
            r2 = goals_of(mesh, tpl, only, params.model_copy(update={"keypoint_max_jump": np.inf}), use_frames)
            return tuple(x + y for x, y in zip(r1, r2))

        hfm.keypoint_goals = keypoint_goals
    elif a.variant == "relax":
        step = hfm.hfm_step

        def hfm_step(sim, tpl, previous, matches, keypoints, switches, params, cloud=None, samples=None, cloud_drop=(), hand=None):
            y = step(sim, tpl, previous, matches, keypoints, switches, params, cloud, samples, cloud_drop, hand)
            sim.step(a.relax_steps)  # every pin released: single-vertex spikes pulled out by a control retract
            return (np.array(sim.positions[0], np.float64), *y[1:])

        hfm.hfm_step = hfm_step
    elif a.variant == "hand_rigid":
        from scipy.spatial import cKDTree
        from scipy.spatial.transform import Rotation as _R

        grasp = hfm.hand_grasp

        def hand_grasp(mesh, motion, held, params, rest=None):
            """The pipeline's held set; each hand (hand points clustered, 5 cm single linkage)
            moves the held vertices nearest it by one rigid motion (Kabsch of its points from
            t-1 to t), not each vertex by its own median."""
            held, targets = grasp(mesh, motion, held, params, rest)
            if not len(held):
                return held, targets
            p0, p1 = np.asarray(motion.start, np.float64), np.asarray(motion.end, np.float64)
            # the pipeline's hands (since 2026-12-20 a lone point is no hand); --raw-hands: every cluster one
            lab = motion.hands(params.hand_gap, 1 if a.raw_hands else params.min_points)
            owner = lab[cKDTree(p0).query(mesh[held])[1]]
            near = np.ones(len(p0), bool)
            if a.near_only:  # the hand points near what it holds (the fingers), not the arm
                near = cKDTree(mesh[held]).query(p0)[0] < params.motion_radius
            out = targets.copy()
            for c in np.unique(owner):
                pts = (lab == c) & near
                if not pts.any():
                    pts = lab == c
                c0, c1 = p0[pts].mean(axis=0), p1[pts].mean(axis=0)
                if pts.sum() >= 3 and a.ransac:
                    rot, c0, c1 = _ransac_turn(p0[pts], p1[pts], a.ransac)
                    if rot.magnitude() > a.max_turn:
                        rot, c0, c1 = _R.identity(), p0[pts].mean(axis=0), p1[pts].mean(axis=0)
                elif pts.sum() >= 3:
                    rot, _ = _R.align_vectors(p1[pts] - c1, p0[pts] - c0)
                    if rot.magnitude() > a.max_turn:  # a turn this large between frames is flow noise
                        rot = _R.identity()
                else:
                    rot = _R.identity()
                sel = owner == c
                out[sel] = rot.apply(mesh[held][sel] - c0) + c1
            fs["drops"].append((fs["frame"].index, len(np.unique(owner)), int(len(held))))
            return held, out

        def _ransac_turn(p0, p1, inlier):
            """The hand's rigid motion by RANSAC over its flow pairs (Open3D), refitted by Kabsch
            on the inliers (within ``inlier`` m): flow outliers (fingers over cloth, depth
            edges) turn a plain Kabsch fit. Returns (rotation, centre at t-1, centre at t)."""
            import open3d as o3d

            src, dst = (o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p)) for p in (p0, p1))
            corres = o3d.utility.Vector2iVector(np.repeat(np.arange(len(p0), dtype=np.int32)[:, None], 2, axis=1))
            o3d.utility.random.seed(int(cfg.seed))
            res = o3d.pipelines.registration.registration_ransac_based_on_correspondence(
                src, dst, corres, inlier, o3d.pipelines.registration.TransformationEstimationPointToPoint(False), 3, [],
                o3d.pipelines.registration.RANSACConvergenceCriteria(2000, 0.999))
            inl = np.asarray(res.correspondence_set, np.int64)[:, 0] if len(res.correspondence_set) >= 3 else np.arange(len(p0))
            c0, c1 = p0[inl].mean(axis=0), p1[inl].mean(axis=0)
            rot, _ = _R.align_vectors(p1[inl] - c1, p0[inl] - c0)
            return rot, c0, c1

        hfm.hand_grasp = hand_grasp
    elif a.variant == "hand_knn":
        from scipy.spatial import cKDTree

        grasp = hfm.hand_grasp

        def hand_grasp(mesh, motion, held, params, rest=None):
            """The pipeline's held set and motion, except that a held vertex with no hand point
            within ``motion_radius`` takes the median motion of its ``--knn`` nearest hand
            points, not of the whole hand (arm included)."""
            held, targets = grasp(mesh, motion, held, params, rest)
            if not len(held):
                return held, targets
            p0 = np.asarray(motion.start, np.float64)
            step = np.asarray(motion.end, np.float64) - p0
            tree = cKDTree(p0)
            d, _ = tree.query(mesh[held])
            far = d > params.motion_radius
            if far.any():
                _, idx = tree.query(mesh[held][far], k=min(a.knn, len(p0)))
                idx = idx.reshape(far.sum(), -1)
                targets = targets.copy()
                targets[far] = mesh[held][far] + np.median(step[idx], axis=1)
            fs["drops"].append((fs["frame"].index, int(far.sum()), int(len(held))))
            return held, targets

        hfm.hand_grasp = hand_grasp
    elif a.variant == "strain_log":
        step = hfm.hfm_step

        def hfm_step(sim, tpl, previous, matches, keypoints, switches, params, cloud=None, samples=None, cloud_drop=(), hand=None):
            y = step(sim, tpl, previous, matches, keypoints, switches, params, cloud, samples, cloud_drop, hand)
            e = np.unique(np.sort(np.concatenate([tpl.faces[:, [0, 1]], tpl.faces[:, [1, 2]], tpl.faces[:, [2, 0]]]), axis=1), axis=0)
            rest = np.linalg.norm(tpl.vertices[e[:, 0]] - tpl.vertices[e[:, 1]], axis=1)
            strain = np.linalg.norm(y[0][e[:, 0]] - y[0][e[:, 1]], axis=1) / rest
            held = set(np.asarray(hand[0] if hand is not None else [], np.int64).tolist())
            mv, _ = hfm.match_controls(previous, matches, params) if matches is not None else (np.zeros(0, np.int64), None)
            kinds = []
            for k in np.argsort(strain)[::-1][:5]:
                tags = []
                for v in e[k]:
                    t = "hand" if v in held else "cloud" if v in set(y[3].tolist()) else "match" if v in set(mv.tolist()) else "free"
                    tags.append(t)
                kinds.append((round(float(strain[k]), 2), "/".join(tags), round(float(tpl.uv[e[k, 0], 0]), 2)))
            fs["drops"].append((fs["frame"].index, round(float(np.percentile(strain, 99)), 2), kinds))
            return y

        hfm.hfm_step = hfm_step
    elif a.variant == "hand_rows":
        grasp = hfm.hand_grasp

        def hand_grasp(mesh, motion, held, params, rest=None):
            held, targets = grasp(mesh, motion, held, params, rest)
            if not len(held):
                return held, targets
            cols = fs["tpl"].cols
            rows = np.unique(held // cols)
            if a.fill_gap:  # rows between two held rows at most --fill-gap apart, and to an end that near
                rows = np.unique(np.concatenate([np.arange(r0, r1 + 1) for r0, r1 in zip(rows[:-1], rows[1:]) if r1 - r0 <= a.fill_gap + 1] + [rows]))
                last = fs["tpl"].rows - 1
                if rows.max() >= last - a.fill_gap:
                    rows = np.union1d(rows, np.arange(rows.max(), last + 1))
                if rows.min() <= a.fill_gap:
                    rows = np.union1d(rows, np.arange(0, rows.min() + 1))
            disp = targets - mesh[held]
            out = (rows[:, None] * cols + np.arange(cols)[None]).ravel()
            # each added vertex moves as the held vertex nearest it along the tie (its row's, or the nearest row's)
            src = np.argmin(np.abs((out // cols)[:, None] - (held // cols)[None]) * 1000 + np.abs((out % cols)[:, None] - (held % cols)[None]), axis=1)
            fs["drops"].append((fs["frame"].index, int(len(held)), int(len(out))))
            return out, mesh[out] + disp[src]

        hfm.hand_grasp = hand_grasp
    elif a.variant:
        raise SystemExit(f"unknown variant {a.variant!r}")
    if a.hand_first:  # with any variant: the hand's held vertices are neither key regions nor match controls
        step_hf, match_hf = hfm.hfm_step, hfm.match_controls

        def hfm_step(sim, tpl, previous, matches, keypoints, switches, params, cloud=None, samples=None, cloud_drop=(), hand=None):
            held = np.asarray(hand[0], np.int64) if switches.use_hand and hand is not None else np.zeros(0, np.int64)
            if keypoints is not None and len(held):
                keypoints = np.array(keypoints, np.float64, copy=True)
                for k, kv in enumerate(tpl.keypoints):
                    if np.isin(tpl.grasp_region(int(kv), params.keypoint_radius), held).any():
                        keypoints[k] = np.nan

            def match_controls(mesh, m, prm, exclude=()):
                return match_hf(mesh, m, prm, exclude=np.r_[np.asarray(exclude, np.int64), held])

            with patch.object(hfm, "match_controls", match_controls):
                return step_hf(sim, tpl, previous, matches, keypoints, switches, params, cloud, samples, cloud_drop, hand)

        hfm.hfm_step = hfm_step
    if a.guard_pairs:  # with any variant: what the first fit's new intersecting triangles are
        guard_in = hfm._guard

        def _guard(sim, tpl, prev, matches, kp, switches, params, first, base, cloud=None, samples=None, hand=None):
            pairs = hfm.self_intersections(first[0], tpl.faces)
            if len(pairs) > base:
                held = set(np.asarray(hand[0] if hand is not None else [], np.int64).tolist())
                fu = tpl.uv[tpl.faces, 0].mean(axis=1)  # each face's u
                fh = np.array([sum(int(v) in held for v in f) for f in tpl.faces])  # each face's held corners
                fs.setdefault("pairs", []).append((fs["frame"].index, len(pairs) - base, sorted({(round(float(fu[i]), 2), int(fh[i]), round(float(fu[j]), 2), int(fh[j])) for i, j in pairs})[:12]))
            out = guard_in(sim, tpl, prev, matches, kp, switches, params, first, base, cloud, samples, hand)
            if len(pairs) > base:
                fs["pairs"][-1] += (out[2],)
            return out

        hfm._guard = _guard

    if a.cloud_log:  # with any variant: which material each cloud control pulls, against the truth's at its point
        inext_cl = hfm._inextensible

        def _inextensible(tpl, previous, regions, centres, goals, verts, targets, checked, params, cloud_drop=(), voters=None):
            out = inext_cl(tpl, previous, regions, centres, goals, verts, targets, checked, params, cloud_drop, voters)
            f = fs["frame"]
            gt = transfer(fs["ttpl"].uv, fs["ttpl"].faces, fs["truth"].frames[f.index].mesh_gt[0], tpl.uv)
            v_in, v_out, keep = np.asarray(verts, np.int64), out[3], out[5]
            u = tpl.uv[:, 0]
            rows = []
            # the controls the check kept: key regions (by their key vertices) and matches or the hand's
            kept_v = np.r_[np.array([np.intersect1d(r, tpl.keypoints)[0] for r in out[0]], np.int64), v_in[:checked][keep[:checked]]]
            kept_t = np.r_[np.reshape([g.position for g in out[2]], (-1, 3)), np.reshape(targets, (-1, 3))[:checked][keep[:checked]]]
            for i in range(checked, len(v_in)):
                t = np.reshape(targets, (-1, 3))[i]
                true_u = float(u[np.argmin(np.linalg.norm(gt - t, axis=1))])
                # what kept the nearest vertex from its point: the kept controls it could not reach (u, excess cm)
                exc = hfm.stretch_excess(tpl.vertices[[v_in[i]]], t[None], tpl.vertices[kept_v], kept_t, params.max_strain, params.strain_tol)[0]
                block = sorted(((round(float(u[kept_v[j]]), 2), round(100 * float(exc[j]), 1)) for j in np.nonzero(exc > 0)[0]), key=lambda x: -x[1])[:3]
                rows.append((round(true_u, 2), round(float(u[v_in[i]]), 2), round(float(u[v_out[i]]), 2) if keep[i] else None, block))
            fs.setdefault("cloud", []).append((f.index, rows))
            return out

        hfm._inextensible = _inextensible
    if a.hand_fate:  # with any variant: what becomes of each held vertex in each fit
        from scipy.spatial import cKDTree

        inext_fate, grasp_fate = hfm._inextensible, hfm.hand_grasp
        def hand_grasp(mesh, motion, held, params, rest=None):
            held, targets = grasp_fate(mesh, motion, held, params, rest)
            fs["hands_now"] = 0
            if len(held) and params.motion == "hand":  # the hands the held cloth follows, as hand_grasp counts them
                label = motion.hands(params.hand_gap, params.min_points)
                fs["hands_now"] = len(np.unique(label[cKDTree(motion.start).query(mesh[held])[1]]))
            return held, targets

        def _inextensible(tpl, previous, regions, centres, goals, verts, targets, checked, params, cloud_drop=(), voters=None):
            out = inext_fate(tpl, previous, regions, centres, goals, verts, targets, checked, params, cloud_drop, voters)
            held = fs.get("hand_now", np.zeros(0, np.int64))
            r_in = np.concatenate(regions) if regions else np.zeros(0, np.int64)
            r_out = np.concatenate(out[0]) if out[0] else np.zeros(0, np.int64)
            v = np.asarray(verts, np.int64)[:checked]
            kept = v[out[5][:checked]]
            fate = {"region": np.isin(held, r_out), "region dropped": np.isin(held, r_in) & ~np.isin(held, r_out),
                    "control": np.isin(held, kept), "control dropped": np.isin(held, v) & ~np.isin(held, kept) & ~np.isin(held, r_in),
                    "cloud_drop": np.isin(held, np.asarray(cloud_drop, np.int64)) & ~np.isin(held, np.r_[r_in, v])}
            free = ~np.any(list(fate.values()), axis=0) if len(held) else np.zeros(0, bool)
            if len(held):
                fs.setdefault("fate", []).append((fs["frame"].index, fs.get("hands_now", 0), int(len(held)))
                                                 + tuple(int(m.sum()) for m in fate.values()) + (int(free.sum()),))
            return out

        hfm.hand_grasp, hfm._inextensible = hand_grasp, _inextensible

    if a.hand_fate:  # which vertices the hand holds in the fit under way
        step_hand = hfm.hfm_step

        def hfm_step(sim, tpl, previous, matches, keypoints, switches, params, cloud=None, samples=None, cloud_drop=(), hand=None):
            fs["hand_now"] = np.asarray(hand[0], np.int64) if switches.use_hand and hand is not None else np.zeros(0, np.int64)
            return step_hand(sim, tpl, previous, matches, keypoints, switches, params, cloud, samples, cloud_drop, hand)

        hfm.hfm_step = hfm_step

    switches = dict(kv.split("=", 1) for kv in a.switch)  # e.g. use_hand=false
    if a.no_gate:
        switches["gate_keypoints"] = "false"
    if a.no_guard:
        switches["keep_topology"] = "false"
    if switches:
        from dataclasses import replace as _replace_switches

        import yaml

        hfm.METHODS[a.method] = _replace_switches(hfm.METHODS[a.method], **{k: bool(yaml.safe_load(v)) for k, v in switches.items()})
    if a.kp_over_hand:
        def hand_loses(tpl_, params_, regions, goals, verts, targets, voters):
            """A hand control (a non-voter) whose target stretches the cloth against a key
            region's is dropped before the check: the key region wins."""
            if not regions:
                return np.zeros(0, np.int64)
            keys = np.array([np.intersect1d(r, tpl_.keypoints)[0] for r in regions], np.int64)
            h = np.nonzero(~voters)[0]
            return h[stretching(tpl_.vertices[verts[h]], targets[h], tpl_.vertices[keys],
                                np.reshape([g.position for g in goals], (-1, 3)), params_)]

        drop_before_check(hand_loses, "kh")
    log = logger(a.log)
    st = segment_start(a.key, a.method, a.start, a.set)
    cfg, spec, params, tpl, truth, ttpl, frames, start, held = (
        st[k] for k in ("cfg", "spec", "params", "tpl", "truth", "ttpl", "frames", "start", "held"))
    if a.hidden_margin != "params":
        margin = None if a.hidden_margin == "null" else float(a.hidden_margin)
        params = params.model_copy(update={"hand": params.hand.model_copy(update={"hidden_margin": margin})})
    if a.start is None and (a.variant == "perturb" or a.perturb):  # a chained segment (--start, read by segment_start) is not perturbed again
        start = start + np.random.default_rng(a.noise_seed).normal(0.0, a.noise, start.shape)
    detect = None
    if hfm.METHODS[a.method].use_keypoints:
        net, _, _ = load_checkpoint(st["detector"])
        det = KeypointDetector(net, cfg.keypoints.net, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=st["tpl"].keypoint_arclength())

        def detect(points, colours, hand_points=None):
            return det.predict(points, colours, hand=hand_points)[0].poses

        if a.variant == "oracle_keypoints" or a.oracle_kp:  # the true poses of t: an upper bound for the detector
            from tiebot.eval.keypoints import true_keypoint_poses
            from tiebot.stages.keypoint_table import visible_keypoints

            kp_uv = st["tpl"].uv[st["tpl"].keypoints]

            def detect(points, colours, hand_points=None):
                t = fs["frame"].index
                poses = true_keypoint_poses(ttpl, truth.frames[t].mesh_gt[0], kp_uv)
                if a.oracle_seen:  # as a perfect detector on the cloud could: the hidden ones unknown
                    seen = visible_keypoints(np.asarray(points, np.float64), poses)
                    poses = poses.copy()
                    poses[~seen] = np.nan
                    fs.setdefault("drops", []).append((t, np.nonzero(~seen)[0].tolist()))
                return poses

    from tiebot.render.camera import frame_camera

    seg = st["seg"]

    if a.variant == "hidden_rigid":  # frame t's hand pixels (dilated 2 px), camera and depth
        import cv2

        from tiebot.perception.hand import hand_pixels

        fs["hand_view"] = {}
        for f in frames:
            rec = seg.frames[f.index]
            cam = frame_camera(seg.calibration, rec)
            _, rc = hand_pixels(cam, rec.depth, rec.mask, rec.points, params.hand)
            if len(rc) < params.hand.min_points:
                continue
            m = np.zeros((cam.height, cam.width), np.uint8)
            m[rc[:, 0], rc[:, 1]] = 1
            fs["hand_view"][f.index] = (cam, np.asarray(rec.depth, np.float64), cv2.dilate(m, np.ones((5, 5), np.uint8)).astype(bool))

    def seen_through(pos, f):
        """Vertices of ``pos`` (V, 3) where frame ``f``'s depth lies more than ``--margin`` behind them."""
        rec = seg.frames[f.index]
        cam = frame_camera(seg.calibration, rec)
        uv, z = cam.project(pos)
        c, r = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
        inside = np.nonzero((c >= 0) & (c < cam.width) & (r >= 0) & (r < cam.height) & (z > 0))[0]
        d = np.asarray(rec.depth, np.float64)[r[inside], c[inside]]
        ok = np.isfinite(d) & (d > 0)
        out = np.zeros(len(pos), bool)
        out[inside[ok]] = d[ok] > z[inside[ok]] + a.margin
        return out

    true_hands = json.loads(truth.metadata["tiebot"]["hands"])  # per frame, the demo's hand positions (H, 3)
    if a.variant == "oracle_matches":
        from dataclasses import replace

        from tiebot.cloth.material import MaterialLocator

        loc = MaterialLocator(ttpl.uv, ttpl.faces)

        def oracle(f):
            """``f`` with each match's target replaced by where the material its start pixel shows
            truly is at t (``--share``: the share of matches corrected, the tip-most first)."""
            if f.matches is None or len(f.matches) == 0:
                return f
            m = f.matches.copy()
            uv0 = truth.frames[f.index - 1].uv_gt
            H, W = uv0.shape[:2]
            r = np.clip(np.rint(m[:, 1]).astype(int), 0, H - 1)
            c = np.clip(np.rint(m[:, 0]).astype(int), 0, W - 1)
            target = loc.points(truth.frames[f.index].mesh_gt[0], uv0[r, c])
            ok = np.isfinite(target).all(axis=1)
            err = np.linalg.norm(m[:, 7:10] - np.where(ok[:, None], target, 0), axis=1)
            fs["drops"].append((f.index, int(ok.sum()), round(float(np.max(err[ok], initial=0)), 3)))
            m[ok, 7:10] = target[ok]
            return replace(f, matches=m.astype(np.float32))

        frames = [oracle(f) for f in frames]

    if a.variant in ("oracle_hand", "oracle_hidden"):  # every hand point moves by its nearest true hand's step; one label per true hand
        from dataclasses import dataclass
        from dataclasses import replace as _replace_hand

        from scipy.spatial import cKDTree

        from tiebot.perception.hand import HandMotion

        @dataclass
        class OracleHand(HandMotion):
            label: np.ndarray | None = None

            def hands(self, gap, min_points=1):
                return self.label

        # oracle_hidden: a true hand the flow keeps fewer than --hidden-points points of (within
        # 8 cm) gets a 3 x 3 x 3 grid of points (2 cm apart) standing on its grasp, moved by its
        # true step: what a motion prior could at best give for a hand behind an arm.
        grid = np.stack(np.meshgrid(*[np.array([-0.02, 0.0, 0.02])] * 2, np.array([0.0, 0.02, 0.04]), indexing="ij"), -1).reshape(-1, 3)

        def oracle_hand(f):
            h0 = np.asarray(true_hands[f.index - 1], np.float64).reshape(-1, 3)
            h1 = np.asarray(true_hands[f.index], np.float64).reshape(-1, 3)
            m = f.hand
            if a.variant == "oracle_hidden" and len(h0) and len(h1) == len(h0):
                if m is None:
                    rec = seg.frames[f.index - 1]
                    m = HandMotion(np.zeros((0, 3)), np.zeros((0, 3)), np.asarray(rec.points, np.float64),
                                   frame_camera(seg.calibration, rec), rec.depth)
                start, end = [m.start], [m.end]
                for i in range(len(h0)):
                    near = np.linalg.norm(m.start[:, :2] - h0[i, :2], axis=1) < 0.08 if len(m.start) else np.zeros(0, bool)
                    if near.sum() < a.hidden_points:
                        start.append(h0[i] + grid)
                        end.append(h1[i] + grid)
                        fs.setdefault("added", []).append((f.index, i))
                m = _replace_hand(m, start=np.concatenate(start), end=np.concatenate(end))
            if m is None or not m.seen or len(h0) == 0:
                return f
            # a hand gone from the metadata at t (let go): its points keep the flow's motion
            lab = cKDTree(h0).query(m.start)[1]
            end = m.start + (h1 - h0)[lab] if len(h1) == len(h0) else m.end
            fs.setdefault("drops", []).append((f.index, len(h0), np.bincount(lab, minlength=len(h0)).tolist(),
                                               round(float(np.linalg.norm(end - m.end, axis=1).mean()), 3)))
            return _replace_hand(f, hand=OracleHand(m.start, end, m.cloth, m.camera, m.depth, label=lab))

        frames = [oracle_hand(f) for f in frames]

    def true_grasp(t):
        """The demo's grasps between t-1 and t: (vertices whose true position at t-1 lies within
        ``--grasp-radius`` of a true hand, the hand nearest each, true hands at t-1, at t)."""
        h0 = np.asarray(true_hands[t - 1], np.float64).reshape(-1, 3)
        h1 = np.asarray(true_hands[t], np.float64).reshape(-1, 3)
        if not len(h0):
            return np.zeros(0, np.int64), np.zeros(0, np.int64), h0, h1
        d = np.linalg.norm(transfer(ttpl.uv, ttpl.faces, truth.frames[t - 1].mesh_gt[0], tpl.uv)[:, None] - h0[None], axis=2)
        hv = np.nonzero(d.min(axis=1) < a.grasp_radius)[0]
        return hv, np.argmin(d[hv], axis=1), h0, h1

    if a.variant == "oracle_grasp" or a.oracle_grasp:  # the demo's own grasps: what a perfect grasp inference could give
        from dataclasses import replace as _replace_grasp

        def oracle_grasp(mesh, motion, held, params_, rest=None):
            """Held: :func:`true_grasp`'s vertices, where a true hand holds at t-1 and t; each
            moves by its hand's true step (``--grasp-absolute``: to its true place at t)."""
            t = fs["frame"].index
            hv, owner, h0, h1 = true_grasp(t)
            if not len(h0) or len(h1) != len(h0):
                hv = np.zeros(0, np.int64)
            fs.setdefault("grasp", []).append((t, len(hv)))
            if not len(hv):
                return hv, np.zeros((0, 3))
            if a.grasp_absolute:  # the held cloth where the truth has it at t, not moved by the step
                return hv, transfer(ttpl.uv, ttpl.faces, truth.frames[t].mesh_gt[0], tpl.uv[hv])
            return hv, mesh[hv] + (h1 - h0)[owner]

        hfm.hand_grasp = oracle_grasp
        # every frame runs the hand term, also where the cloud shows no hand
        frames = [f if f.hand is not None else _replace_grasp(f, hand=object()) for f in frames]

    if a.variant == "hold_fixed" or a.oracle_set:
        # hold_fixed: a hand keeps what it first took (no growth, no letting go of cloth seen
        # again) until it leaves the view; --oracle-set: the held set is the demo's own grasp
        # (as oracle_grasp), moved by the hand's measured motion
        from tiebot.real2sim.hand_hold import hand_grasp as first_grasp
        from tiebot.real2sim.hand_hold import held_targets

        def fixed_grasp(mesh, motion, held, params_, rest=None):
            if not motion.seen:
                return np.zeros(0, np.int64), np.zeros((0, 3))
            held = np.asarray(held, np.int64)
            note = ()
            if a.oracle_set:
                held, owner, h0, h1 = true_grasp(fs["frame"].index)
            elif not len(held):
                return first_grasp(mesh, motion, held, params_, rest)
            if not len(held):
                return held, np.zeros((0, 3))
            targets = held_targets(mesh, motion, held, params_)
            if a.oracle_set and len(h1) == len(h0):  # the measured step against the true hand's, per held vertex
                err = np.linalg.norm(targets - mesh[held] - (h1 - h0)[owner], axis=1)
                note = (round(float(np.linalg.norm(h1 - h0, axis=1).max()), 3), round(float(err.mean()), 3),
                        round(float(err.max()), 3), len(np.unique(motion.hands(params_.hand_gap, params_.min_points))))
            fs.setdefault("fixed", []).append((fs["frame"].index, len(held), *note))
            return held, targets

        hfm.hand_grasp = fixed_grasp

    if a.variant == "hand_median":  # each hand's step: the component-wise median of its points' flow, not the mean
        from dataclasses import replace as _replace_motion

        import tiebot.real2sim.hand_hold as hand_hold

        mean_targets = hand_hold.held_targets

        def median_targets(mesh, motion, held, params_, tree=None):
            """The pipeline's held_targets on a motion whose every point takes its hand's median
            step, so the mean it takes per hand is that median."""
            label = motion.hands(params_.hand_gap, params_.min_points)
            step = motion.end - motion.start
            for c in np.unique(label):
                step[label == c] = np.median(step[label == c], axis=0)
            return mean_targets(mesh, _replace_motion(motion, end=motion.start + step), held, params_, tree)

        hand_hold.held_targets = median_targets

    atlas = None
    if a.variant == "model_flow":
        import sys
        from dataclasses import replace as _replace_frame

        sys.path.insert(0, str(Path(__file__).parent))
        from model_flow import Atlas, merge, model_matches

        from tiebot.perception.flow import TwoWayFlow
        from tiebot.stages.mesh_sequence import _load_mesh

        def paint(index, positions):
            rec = seg.frames[index]
            return atlas.paint(frame_camera(seg.calibration, rec), positions, np.asarray(rec.color), np.asarray(rec.mask, bool))

        atlas = Atlas(tpl.faces, tpl.uv)
        paint(0, _load_mesh(Path("data/mesh") / spec.case / "align" / "initial.ply", tpl))
        if a.atlas_grow:  # the cells earlier segments saw, from the stored run's fits
            for i in range(1, frames[0].index):
                stored = next((Path("data/mesh") / spec.case).glob(f"*/{a.method}/frame_{i:04d}.ply"))
                paint(i, _load_mesh(stored, tpl))
        mflow = TwoWayFlow()
        log(f"model_flow: atlas {atlas.size}, known {100 * atlas.filled(1):.0f} % / {100 * atlas.filled(-1):.0f} % (sides +/-)")

    def tracked(frames):
        for f in frames:
            if atlas is not None:
                rec = seg.frames[f.index]
                m = model_matches(atlas, frame_camera(seg.calibration, rec), fs["prev"], np.asarray(rec.color),
                                  np.asarray(rec.depth, np.float64), np.asarray(rec.mask, bool), mflow)
                rows = m if a.model_mode == "only" else merge(m, f.matches, fs["prev"], params.match_radius)
                fs["drops"].append((f.index, len(m), 0 if f.matches is None else len(f.matches), len(rows)))
                f = _replace_frame(f, matches=rows)
            fs["frame"] = f
            yield f

    sim = ClothSim(tpl, cfg.tie_material, cfg.sim, device=cfg.device)
    samples = hfm.surface_samples(tpl, 4000, seed=cfg.seed)
    rows = []
    fs["prev"] = start
    fs.update(truth=truth, tpl=tpl, ttpl=ttpl, samples=samples)
    for f, r in zip(frames, hfm.estimate(sim, tpl, tracked(frames), start, hfm.METHODS[a.method], params, detect=detect,
                                          samples=samples, held=held)):
        gt = truth.frames[f.index].mesh_gt[0]
        tip = int(tpl.midline[-1])
        true_tip = transfer(ttpl.uv, ttpl.faces, gt, tpl.uv[[tip]])[0]
        if a.variant == "oracle_tip1" and f is frames[0]:
            # in place: estimate() takes this array as Y_{t-1} of the next frame
            tipv = np.nonzero(tpl.uv[:, 0] >= a.tip_u)[0]
            r.positions[tipv] = transfer(ttpl.uv, ttpl.faces, gt, tpl.uv[tipv])
        fs["prev"] = r.positions
        fs.setdefault("positions", {})[int(f.index)] = np.array(r.positions, copy=True)
        if atlas is not None and a.atlas_grow:
            paint(f.index, r.positions)
        hu = tpl.uv[np.asarray(r.extra["held"], np.int64), 0]
        rows.append({"frame": f.index, "error_m": vertex_error(r.positions, tpl, gt, ttpl), "gauss_ok": same_crossings(r.positions, tpl, gt, ttpl),
                     "guard": r.extra["guard"], "held": len(r.extra["held"]), "intersections": r.intersections,
                     "chamfer_m": r.chamfer, "mesh_to_cloud_m": r.chamfer_mesh_to_cloud,
                     "tip_error_m": float(np.linalg.norm(r.positions[tip] - true_tip)), "true_tip_x": float(true_tip[0]),
                     "tip_x": float(r.positions[tip, 0]), "held_u": (round(float(hu.min()), 2), round(float(hu.max()), 2)) if len(hu) else None})
    if a.save is not None:
        a.save.mkdir(parents=True, exist_ok=True)
        np.save(a.save / "last.npy", r.positions)
        np.savez(a.save / "positions.npz", **{f"frame_{k:04d}": v for k, v in fs["positions"].items()})  # every fit, for per-vertex looks
        (a.save / "held.json").write_text(json.dumps(r.extra["held"]))
        if hfm.METHODS[a.method].use_keypoints:  # no retrain in a replay: the detector it started with
            shutil.copyfile(st["detector"], a.save / "detector.pt")
        pd.DataFrame(rows).to_csv(a.save / "frames.csv", index=False)
    new = pd.DataFrame(rows).set_index("frame")
    old = stored_errors(spec.case, new.index)
    log(f"RESULT {a.key} {a.method} variant={a.variant or 'none'}{''.join(' --set ' + x for x in a.set)}: error mean {new.error_m.mean():.4f} m (stored {old[a.method].mean():.4f}; "
        f"no_kp {old['no_kp'].mean():.4f}, no_lf {old['no_lf'].mean():.4f}); last frame {new.error_m.iloc[-1]:.4f} "
        f"(stored {old[a.method].iloc[-1]:.4f}); Gauss {100 * new.gauss_ok.mean():.0f} %; max intersections {new.intersections.max()}")
    log("RESULT per frame (frame, new, stored, held, guard): " + str([(int(i), round(float(e), 3), round(float(o), 3), int(h), g)
                                                                      for i, e, o, h, g in zip(new.index, new.error_m, old[a.method], new.held, new.guard)]))
    if a.variant == "visible_vertices":
        seen_f = {}
        for i, n, g, m, k in fs.get("vis_log", []):
            seen_f.setdefault(i, (n, g, m, k))  # the first call of each frame (its fit)
        log(f"RESULT visible_vertices (frame, matches, vertices seen, matches within match_radius of any vertex, kept): {[(i,) + v for i, v in seen_f.items()]}")
    if a.variant == "cloud_side":
        log(f"RESULT cloud_side (frame, side-mismatched points, unexplained points): {fs['side_pulls']}")
    log("RESULT tip (frame, tip error m, tip x, true tip x, held u range): " + str([
        (int(i), round(e, 3), round(x, 3), round(tx, 3), h) for i, e, x, tx, h in zip(new.index, new.tip_error_m, new.tip_x, new.true_tip_x, new.held_u)]))
    if a.variant in ("held_hidden", "held_free_vote", "held_hidden_grown", "held_hidden_far"):
        log(f"RESULT held_hidden (frame, held let go in free space, held, their u range, their min and max distance to the hand m), every call: {fs.get('free_drops', [])}")
    if a.variant == "hidden_rigid":
        log(f"RESULT hidden_rigid (frame, hidden by the hand and not held, their u range, seen neighbours), every fit: {fs.get('rigid', [])}")
    if a.variant == "guard_cands":
        log("RESULT guard_cands (frame, base, first fit, [redos in the guard's order], note of the one kept; "
            "a fit: (intersections, cloud->mesh m, mesh->cloud m, error m, cloud+hand controls)):")
        for row in fs["drops"]:
            log(f"  {row}")
    if a.variant == "guard_log":
        log(f"RESULT guard (frame, new intersecting pairs, held, held near them, u range near them): {fs['drops']}")
    if a.guard_pairs:
        log(f"RESULT guard pairs (frame, new pairs, [(u, held corners, u, held corners)] of up to 12, note): {fs.get('pairs', [])}")
    if a.cloud_log:
        log("RESULT cloud controls (frame, [(true u at the target, u of the nearest free vertex, u of the vertex pulled or None: dropped, [(u, cm over its reach) of up to 3 kept controls the nearest vertex could not reach from its point])]), every fit:")
        for row in fs.get("cloud", []):
            log(f"  {row}")
    if a.hand_fate:
        log("RESULT hand fate (frame, hands, held, in a key region, in a dropped key region, match or hand control, "
            "control dropped by the stretch check, in cloud_drop, free), every fit: " + str(fs.get("fate", [])))
    if a.variant == "hand_rows":
        log(f"RESULT hand_rows (frame, held, held after the fill): {fs['drops']}")
    if a.variant in ("hand_knn", "hand_rigid"):
        log(f"RESULT {a.variant} (frame, far held vertices or hands, held): {fs['drops']}")
    if a.variant == "strain_log":
        log(f"RESULT strain (frame, p99 edge strain, [(strain, vertex kinds, u)] of the 5 most stretched edges, every hfm_step call): {fs['drops']}")
    if a.variant == "model_flow":
        log(f"RESULT model_flow (frame, model rows, frame-to-frame rows, rows used): {fs['drops']}")
    if a.variant == "regions_back":
        log(f"RESULT regions_back (frame, keypoints whose regions the stretch check dropped, refitted without): {fs.get('drops', [])}")
    if a.hand_wins:
        log(f"RESULT hand_wins (frame, matches dropped for the hand) where any: {[x for x in fs.get('hand_wins', []) if x[1]]}")
    if fs.get("fixed"):
        log(f"RESULT fixed hold (frame, held): {fs['fixed']}")
    if a.variant == "oracle_grasp" or a.oracle_grasp:
        log(f"RESULT oracle_grasp (frame, held): {fs.get('grasp', [])}")
    if a.kp_over_hand:
        log(f"RESULT kp_over_hand (frame, hand controls dropped for key regions, hand controls): {fs.get('kh', [])}")
    if a.variant == "oracle_hidden":
        log(f"RESULT oracle_hidden (frame, true hand given grid points): {fs.get('added', [])}")
    if a.variant in ("oracle_hand", "oracle_hidden"):
        log(f"RESULT oracle_hand (frame, true hands, hand points per true hand, mean correction of the flow m): {fs.get('drops', [])}")
    if a.variant == "oracle_matches":
        log(f"RESULT oracle (frame, matches corrected, largest correction m): {fs['drops']}")
    if a.variant in ("kp_through", "kp_through_all"):
        log(f"RESULT {a.variant} unseen regions (frame, [(keypoint, share seen through, on cloud, kept)]): {fs['drops']}")
    if a.variant in ("kp_agree", "kp_frame"):
        log(f"RESULT {a.variant} matched regions (frame, [(keypoint, detection to match-implied m, used)]): {fs['drops']}")
    if a.variant in ("free_space", "free_space_cmp", "kp_after_hand"):
        log(f"RESULT {a.variant} drops (frame, [(keypoint, share seen through)]): {fs['drops']}")


if __name__ == "__main__":
    main()
