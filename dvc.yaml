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
      - tiebot/eval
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
      - tiebot/eval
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
      - tiebot/perception/keypoints.py
      - tiebot/perception/segment.py
      - tiebot/real2sim/keypoint_data.py
      - tiebot/real2sim/keypoint_retrain.py
      - tiebot/render
      - tiebot/eval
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
    outs:
      - reports/table3:
          cache: false
    metrics:
      - reports/metrics/keypoint_table.json:
          cache: false
