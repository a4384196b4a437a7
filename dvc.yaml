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
      - tiebot/cloth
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
