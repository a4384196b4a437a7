#!/bin/bash
# Device call 3 of 3 (scripts/device/bundle.sh): join the xz bundle, install it into /tmp/site,
# build fpsample, then time one keypoint retrain (training on the saved clouds; simulation on
# CUDA) and HFM on CUDA (the first run compiles the kernels: minutes). Logs and tables go to $OUT.
set -e
REPO=$PWD
export PYTHONUNBUFFERED=1
cp .gpu/r2/part.ab /tmp/w/
cd /tmp/w && cat part.aa part.ab | xz -d | tar xf - && cd files
mkdir -p /tmp/site && cp -r warp warp_lang-*.dist-info /tmp/site/
# Newton 1.8 builds its model with CPU kernels (colouring, vertex adjacency): Warp's CPU compiler,
# carried by the third call (.gpu/r3), goes back beside warp.so.
xz -dc /tmp/w/warp-clang.so.xz > /tmp/site/warp/bin/warp-clang.so
python3 -m pip install -q --no-deps --no-index --no-compile --target /tmp/site *.whl 2>&1 | tail -3
tar xzf fpsample-1.0.2.tar.gz && cd fpsample-1.0.2
EXT=$(python3 -c 'import sysconfig; print(sysconfig.get_config_var("EXT_SUFFIX"))')
mkdir -p /tmp/site/fpsample && cp src/fpsample/__init__.py /tmp/site/fpsample/
g++ -O3 -std=c++17 -shared -fPIC -DVERSION_INFO=1.0.2 $(PYTHONPATH=/tmp/site python3 -m pybind11 --includes) src/lib.cpp -o /tmp/site/fpsample/_fpsample$EXT
cd $REPO
F=/tmp/w/files
export PYTHONPATH=/tmp/site:$PWD
nvidia-smi -L
python3 -c "import warp as wp, newton, fpsample; wp.init(); print('cuda devices', wp.get_cuda_device_count(), newton.__version__)"
set +e
S=.gpu/r2/stub_run.py
timeout 200 python3 $S benchmarks/keypoint_retrain.py --device cuda --clouds $F/kpclouds.npz --out $OUT/keypoint_retrain_cuda.md > $OUT/kp.log 2>&1; echo "kp rc $?"
grep -v "it/s" $OUT/kp.log | tail -12
timeout 200 python3 $S benchmarks/hfm_speed.py --inputs $F/flip.npz --device cuda --out $OUT/hfm_cuda.md > $OUT/hfm.log 2>&1; echo "hfm rc $?"
grep -v "it/s" $OUT/hfm.log | tail -14
