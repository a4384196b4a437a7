#!/bin/bash
# Device call 3 of 3 (scripts/device/bundle.sh): join the bundle, install its wheels into /tmp/site,
# build fpsample, time the simulator and HFM on CUDA (graphs against kernel by kernel) and HFM on the host CPU
# (the first run compiles the kernels: minutes).
set -e
REPO=$PWD
cp .gpu/q3/part.ac /tmp/w/
cd /tmp/w && cat part.aa part.ab part.ac > bundle.tar && tar xf bundle.tar && cd files
python3 -m pip install -q --no-deps --target /tmp/site *.whl 2>&1 | tail -3
tar xzf fpsample-1.0.2.tar.gz && cd fpsample-1.0.2
EXT=$(python3 -c 'import sysconfig; print(sysconfig.get_config_var("EXT_SUFFIX"))')
mkdir -p /tmp/site/fpsample && cp src/fpsample/__init__.py /tmp/site/fpsample/
g++ -O3 -std=c++17 -shared -fPIC -DVERSION_INFO=1.0.2 $(PYTHONPATH=/tmp/site python3 -m pybind11 --includes) src/lib.cpp -o /tmp/site/fpsample/_fpsample$EXT
cd $REPO
F=/tmp/w/files
export PYTHONPATH=/tmp/site:$PWD
python3 -c "import fpsample, warp, newton, pycpd; print('imports ok', warp.__version__, newton.__version__)"
nvidia-smi -L
set +e
# Graph capture against kernel by kernel, each in one run (tiebot/cloth/sim.py, sim.graph_capture).
timeout 200 python3 $REPO/.gpu/q3/stub_run.py benchmarks/sim_graph.py --device cuda --settle 60 --out $OUT/sim_graph_cuda.md 2>&1 | grep -v "^Module\|it/s" | tail -10
timeout 200 python3 $REPO/.gpu/q3/stub_run.py benchmarks/hfm_speed.py --inputs $F/inputs.npz --device cuda --kernel-by-kernel --out $OUT/hfm_cuda.md 2>&1 | grep -v "^Module\|it/s" | tail -12
timeout 150 python3 $REPO/.gpu/q3/stub_run.py benchmarks/hfm_speed.py --inputs $F/inputs.npz --device cpu --out $OUT/hfm_cpu_host.md 2>&1 | grep -v "^Module\|it/s" | tail -10
