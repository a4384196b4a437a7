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
