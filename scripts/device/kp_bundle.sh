#!/bin/bash
# Packs what the `device` image lacks for the keypoint stages (scripts/device/kp_paper.py) into
# three parts, one per `run` call (64 MiB with the ~12 MB working tree): .gpu/r1 and .gpu/r2
# (<= 53 MB each: warp-lang 1.19 unpacked, the wheels, PyBullet's stripped module) and .gpu/r3
# (Warp's CPU compiler, warp-clang.so, xz, ~20 MB; Newton builds its model and the labels' BVH
# queries run with CPU kernels) plus the knot demo's inputs and the real tie1 folder (~28 MB). .gpu/ must be
# git-excluded (.git/info/exclude), or the working tree carries it.
#   WHEELS: cp312 wheels of warp-lang 1.19, newton 1.8, mcap, mcap-protobuf-support,
#     mcap-ros2-support, foxglove-schemas-protobuf, protobuf, zstandard, lz4, pydantic (+core,
#     annotated_types, typing_*), plyfile, pygeodesic, trimesh (`pip download --no-deps --only-binary=:all:
#     --python-version 3.12 --platform manylinux2014_x86_64 ...`), and the fpsample sdist (no
#     cp312 wheel: built there with g++).
#   PYBULLET_WHEEL: PyPI has no cp312 build in this workplace's index: build one from the sdist
#     with Python 3.12 and numpy 2 (`pip wheel --no-deps --no-build-isolation pybullet==3.2.7`,
#     ~6 min on 2 cores); only its module is carried, stripped (108 MB -> 8 MB, 2.4 MB xz).
#   INITIAL (optional): an initial detector to start Table 3 from (e.g. models/keypoints/initial.pt).
#   bash scripts/device/kp_bundle.sh WHEELS PYBULLET_WHEEL [INITIAL]
# Then, each call within 30 s of the last (a machine stays warm 30 s), see kp_install.sh:
#   run carry [.gpu/r3]: bash scripts/device/kp_install.sh 1
#   run carry [.gpu/r1]: bash scripts/device/kp_install.sh 2
#   run carry [.gpu/r2]: bash scripts/device/kp_install.sh 3 && <a tiny kp_paper.py run: the first CUDA compile>
#   run: <the stage, kp_paper.py keypoint_table --templates /tmp/w/in/templates --truth /tmp/w/in/demo
#        --input /tmp/w/in/segment --models /tmp/w/models --reports /tmp/w/reports --set train.lr=0.003
#        net.points=1024 eval.frames=4 eval.real=/tmp/w/in/tie1>, then copy reports to $OUT
# (The paper's lr 1e-4 undertrains our net: docs/keypoints.md, "The training budget".)
# Measured (session 49, an H200): the install call with its tiny run takes ~4.5 min (mostly the
# first CUDA compile), and the stage at eval.frames=4 ran past a 570-s limit after saving all of
# models/table3/ (scoring was cut off): bring back the checkpoints (tar them into $OUT) and decode
# the rows with scripts/prototypes/table3_iterative.py; the log tells each retrain's seconds.
set -e
WHEELS=$1; PYB=$2; INITIAL=$3
. "$(dirname "$0")/pack.sh"
pack_wheels "$WHEELS" 'open3d*'
mkdir -p .gpu/r3/data .gpu/bundle/pyb && (cd .gpu/bundle/pyb && unzip -q "$PYB" 'pybullet.cpython-*.so' && strip pybullet.cpython-*.so && mv pybullet.cpython-*.so ../files/)
rm -rf .gpu/bundle/pyb
pack_split
cp -r ../shared/data/tiebot-web/tie1 .gpu/r3/data/ && cp data/templates/tie.ply .gpu/r3/data/ && cp data/demo/knot.mcap .gpu/r3/data/demo_knot.mcap && cp data/segment/knot.mcap .gpu/r3/data/segment_knot.mcap
if [ -n "$INITIAL" ]; then cp "$INITIAL" .gpu/r3/initial.pt; fi
rm -rf .gpu/bundle
du -sh .gpu/r1 .gpu/r2 .gpu/r3
