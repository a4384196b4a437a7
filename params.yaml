# tiebot parameters. Validated at load (tiebot/config.py): unknown keys and bad values fail.
# Units: metres, seconds, radians. Switch size with `profile` (see docs/params.md):
#   dvc exp run -S profile=paper
profile: cpu            # cpu (default, 2 cores, minutes) | paper (paper-size, GPU when present)
seed: 0
device: cpu             # cpu | cuda

camera:                 # overhead RGB-D camera, like the paper's Kinect
  width: 640
  height: 480
  fx: 525.0
  fy: 525.0
  cx: 319.5
  cy: 239.5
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

render:
  texture_size: 1024
  front_color: [178, 34, 40]
  back_color: [40, 62, 150]
  table_color: [205, 200, 190]
  side_offset: 0.0003
  view_margin: 1.15

profiles:
  paper:                # deep-merged over the values above when profile: paper
    device: cuda
    template:
      tie:
        rows: 157
        cols: 9
      towel:
        rows: 46
        cols: 27
    render:
      texture_size: 2048
