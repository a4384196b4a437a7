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
