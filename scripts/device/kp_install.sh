#!/bin/bash
# Device calls 1-3 of scripts/device/kp_bundle.sh's parts: 1 and 2 copy their part to /tmp/w
# (the machine keeps /tmp while warm; 1 also the inputs, and an initial detector trained
# elsewhere, .gpu/r3/initial.pt, to /tmp/w/models), 3 joins the bundle, installs it into /tmp/site, builds
# fpsample, lays out the knot inputs (and tie1) under /tmp/w/in and checks the imports. Then:
#   export PYTHONPATH=/tmp/site:$PWD; python3 scripts/device/kp_paper.py keypoints --cases knot \
#     --templates /tmp/w/in/templates --truth /tmp/w/in/demo --input /tmp/w/in/segment --models /tmp/w/models ...
set -e
mkdir -p /tmp/w
case $1 in
1) cp .gpu/r3/warp-clang.so.xz /tmp/w/ && mkdir -p /tmp/w/in/templates /tmp/w/in/demo /tmp/w/in/segment \
     && cp .gpu/r3/data/tie.ply /tmp/w/in/templates/ && cp .gpu/r3/data/demo_knot.mcap /tmp/w/in/demo/knot.mcap \
     && cp .gpu/r3/data/segment_knot.mcap /tmp/w/in/segment/knot.mcap && cp -r .gpu/r3/data/tie1 /tmp/w/in/ \
     && if [ -f .gpu/r3/initial.pt ]; then mkdir -p /tmp/w/models && cp .gpu/r3/initial.pt /tmp/w/models/; fi \
     && ls -la /tmp/w /tmp/w/in/* /tmp/w/models; exit 0 ;;
2) cp .gpu/r1/part.aa /tmp/w/ && ls -la /tmp/w; exit 0 ;;
3) ;;
*) echo "usage: kp_install.sh 1|2|3" >&2; exit 2 ;;
esac
cp .gpu/r2/part.ab /tmp/w/
bash scripts/device/site_install.sh
nvidia-smi -L
PYTHONPATH=/tmp/site:$PWD python3 -c "import warp as wp, newton, fpsample, pybullet, mcap, pygeodesic, pydantic; wp.init(); print('cuda devices', wp.get_cuda_device_count(), newton.__version__, pybullet.isNumpyEnabled())"
