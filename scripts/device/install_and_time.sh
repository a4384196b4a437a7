#!/bin/bash
# Device call 3 of 3 (scripts/device/bundle.sh): join the xz bundle, install it into /tmp/site,
# build fpsample, then time one keypoint retrain (training on the saved clouds; simulation on
# CUDA) and HFM on CUDA (the first run compiles the kernels: minutes). Logs and tables go to $OUT.
set -e
export PYTHONUNBUFFERED=1
cp .gpu/r2/part.ab /tmp/w/
bash scripts/device/site_install.sh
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
