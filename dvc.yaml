# The pipeline DAG: the single source of truth (flows/pipeline.py reads this file).
# Each stage is `tiebot <stage>`; deps list the code and inputs it reads.
stages:
  template:
    cmd: tiebot template --params params.yaml --out data/templates --reports reports
    deps:
      - tiebot/cli.py
      - tiebot/config.py
      - tiebot/cloth/template.py
      - tiebot/io
      - tiebot/render
      - tiebot/stages/template.py
    params:
      - profile
      - profiles
      - seed
      - camera
      - template
      - render
    outs:
      - data/templates
      - reports/templates:
          cache: false
    metrics:
      - reports/metrics/template.json:
          cache: false
  demo:
    cmd: tiebot demo --params params.yaml --out data/demo --reports reports
    deps:
      - tiebot/cli.py
      - tiebot/config.py
      - tiebot/cloth/sim.py
      - tiebot/cloth/template.py
      - tiebot/cloth/topology.py
      - tiebot/demo
      - tiebot/io
      - tiebot/render
      - tiebot/stages/demo.py
    params:
      - profile
      - profiles
      - seed
      - device
      - camera
      - sim
      - demo
      - render
    outs:
      - data/demo
      - reports/demo:
          cache: false
    metrics:
      - reports/metrics/demo.json:
          cache: false
  segment:
    cmd: tiebot segment --params params.yaml --input data/demo --out data/segment --reports reports
    deps:
      - data/demo
      - tiebot/cli.py
      - tiebot/config.py
      - tiebot/eval/perception.py
      - tiebot/io
      - tiebot/nets
      - tiebot/perception
      - tiebot/render
      - tiebot/stages/segment.py
    params:
      - profile
      - profiles
      - seed
      - demo.cases
      - segment
    outs:
      - data/segment
      - reports/segment:
          cache: false
    metrics:
      - reports/metrics/segment.json:
          cache: false
  match:
    cmd: tiebot match --params params.yaml --input data/segment --truth data/demo --out data/match --reports reports
    deps:
      - data/demo
      - data/segment
      - tiebot/cli.py
      - tiebot/config.py
      - tiebot/cloth/material.py
      - tiebot/cloth/template.py
      - tiebot/eval/perception.py
      - tiebot/eval/truth.py
      - tiebot/io
      - tiebot/nets
      - tiebot/perception
      - tiebot/render
      - tiebot/stages/match.py
    params:
      - profile
      - profiles
      - seed
      - demo
      - match
    outs:
      - data/match
      - reports/match:
          cache: false
    metrics:
      - reports/metrics/match.json:
          cache: false
  keypoints:
    cmd: tiebot keypoints --params params.yaml --templates data/templates --input data/segment --truth data/demo --models models/keypoints --out data/keypoints --reports reports
    deps:
      - data/templates/tie.ply
      - data/demo
      - data/segment
      - tiebot/cli.py
      - tiebot/config.py
      - tiebot/cloth
      - tiebot/io
      - tiebot/nets
      - tiebot/perception/keypoints.py
      - tiebot/perception/keypoint_ruler.py
      - tiebot/perception/segment.py
      - tiebot/real2sim/keypoint_data.py
      - tiebot/real2sim/keypoint_retrain.py
      - tiebot/render
      - tiebot/eval/keypoints.py
      - tiebot/stages/keypoints.py
    params:
      - profile
      - profiles
      - seed
      - sim
      - tie_material
      - demo.cases
      - demo.tie
      - render
      - keypoints
    outs:
      - models/keypoints/initial.pt
      - data/keypoints
      - reports/keypoints:
          cache: false
    metrics:
      - reports/metrics/keypoints.json:
          cache: false
  keypoint_table:
    cmd: tiebot keypoint_table --params params.yaml --templates data/templates --input data/segment --truth data/demo --models models/keypoints --reports reports
    deps:
      - data/templates/tie.ply
      - data/demo
      - data/segment
      - models/keypoints/initial.pt
      - tiebot/cli.py
      - tiebot/config.py
      - tiebot/cloth
      - tiebot/io
      - tiebot/nets
      - tiebot/perception/flow.py
      - tiebot/perception/hand.py
      - tiebot/perception/keypoints.py
      - tiebot/perception/keypoint_ruler.py
      - tiebot/perception/match.py
      - tiebot/perception/segment.py
      - tiebot/real2sim/hand_hold.py   # not hfm.py: the tracked rows use the hand term alone
      - tiebot/real2sim/keypoint_data.py
      - tiebot/real2sim/keypoint_retrain.py
      - tiebot/real2sim/keypoint_track.py
      - tiebot/render
      - tiebot/eval/keypoints.py
      - tiebot/eval/real_keypoints.py
      - tiebot/eval/real_tie1.py
      - tiebot/eval/truth.py
      - tiebot/stages/keypoints.py
      - tiebot/stages/keypoint_table.py
    params:
      - profile
      - profiles
      - seed
      - sim
      - tie_material
      - template.tie.keypoint_fractions
      - demo.tie
      - camera
      - render
      - keypoints
      - mesh_sequence.hfm.hand             # the hand's points and the tracked rows' hand term
      - mesh_sequence.hfm.keypoint_radius  # the tracked rows' keypoint regions
    outs:
      - models/keypoints/table3
      - reports/table3:
          cache: false
    metrics:
      - reports/metrics/keypoint_table.json:
          cache: false
  mesh_align:
    foreach: [knot, flip, ring_lift, fold]
    do:
      cmd: tiebot mesh_align --params params.yaml --case ${item} --templates data/templates --input data/segment --truth data/demo --out data/mesh
      deps:
        - data/templates/tie.ply
        - data/segment/${item}.mcap
        - data/demo/${item}.mcap
        - tiebot/cli.py
        - tiebot/config.py
        - tiebot/cloth/sim.py
        - tiebot/cloth/template.py
        - tiebot/cloth/material.py
        - tiebot/eval/mesh_error.py
        - tiebot/eval/truth.py
        - tiebot/real2sim/align.py
        - tiebot/stages/mesh_align.py
      params:
        - profile
        - profiles
        - seed
        - sim
        - tie_material
        - demo.tie
        - render.front_color
        - render.back_color
        - mesh_sequence.align
        - mesh_sequence.initial_mesh
      outs:
        - data/mesh/${item}/align
  mesh_sequence:
    foreach: ${mesh_sequence.segments}
    do:
      cmd: tiebot mesh_sequence --params params.yaml --segment ${key} --input data/segment --matches data/match --models models/keypoints --out data/mesh
      deps:
        - data/segment/${item.case}.mcap
        - data/match/${item.case}.mcap
        - data/mesh/${item.case}/${item.prev}
        - models/keypoints/initial.pt
        - tiebot/cli.py
        - tiebot/config.py
        - tiebot/cloth
        - tiebot/nets
        - tiebot/perception/flow.py
        - tiebot/perception/hand.py
        - tiebot/perception/keypoints.py
        - tiebot/perception/keypoint_ruler.py
        - tiebot/real2sim/hand_hold.py
        - tiebot/real2sim/hfm.py
        - tiebot/real2sim/keypoint_data.py
        - tiebot/real2sim/keypoint_retrain.py
        - tiebot/render
        - tiebot/stages/mesh_sequence.py
      params:
        - profile
        - profiles
        - seed
        - sim
        - tie_material
        - render
        - keypoints
        - mesh_sequence.methods
        - mesh_sequence.retrain_methods
        - mesh_sequence.hfm
        - mesh_sequence.cpd
        - mesh_sequence.segments.${key}
      outs:
        - data/mesh/${item.case}/${key}:
            persist: true   # a killed run resumes from its last finished frame (progress.json)
  real2sim_table:
    cmd: tiebot real2sim_table --params params.yaml --truth data/demo --input data/segment --meshes data/mesh --models models/keypoints --reports reports
    deps:
      - data/demo
      - data/segment
      - data/mesh
      - tiebot/cli.py
      - tiebot/config.py
      - models/keypoints/initial.pt
      - tiebot/cloth
      - tiebot/eval/mesh_error.py
      - tiebot/eval/real_keypoints.py
      - tiebot/eval/real_mesh.py
      - tiebot/eval/real_tie1.py
      - tiebot/nets
      - tiebot/perception/hand.py
      - tiebot/perception/keypoints.py
      - tiebot/perception/keypoint_ruler.py
      - tiebot/real2sim/align.py
      - tiebot/real2sim/hand_hold.py
      - tiebot/real2sim/hfm.py
      - tiebot/stages/mesh_align.py
      - tiebot/render
      - tiebot/stages/real2sim_table.py
    params:
      - profile
      - profiles
      - seed
      - render
      - mesh_sequence.methods
      - mesh_sequence.segments
      - mesh_sequence.real
      - mesh_sequence.hfm
      - mesh_sequence.align
      - sim
      - tie_material
      - keypoints.net
      - keypoints.decode
      - template.tie.keypoint_fractions
      - camera
    outs:
      - reports/table2:
          cache: false
    metrics:
      - reports/metrics/mesh_sequence.json:
          cache: false
