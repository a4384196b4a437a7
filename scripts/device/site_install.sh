#!/bin/bash
# On the `device` machine: join the xz bundle /tmp/w/part.aa + part.ab (bundle.sh, kp_bundle.sh),
# install it into /tmp/site (Warp unpacked, its CPU compiler from /tmp/w/warp-clang.so.xz, the
# wheels, any carried extension module such as PyBullet's), and build fpsample (no cp312 wheel)
# with g++. Then: export PYTHONPATH=/tmp/site:$PWD.
set -e
REPO=$PWD
cd /tmp/w && cat part.aa part.ab | xz -d | tar xf - && cd files
mkdir -p /tmp/site && cp -r warp warp_lang-*.dist-info /tmp/site/
# Newton builds its model with CPU kernels (colouring, vertex adjacency): Warp's CPU compiler,
# carried apart (a part of its own), goes back beside warp.so.
xz -dc /tmp/w/warp-clang.so.xz > /tmp/site/warp/bin/warp-clang.so
for so in *.cpython-*.so; do [ -e "$so" ] && cp "$so" /tmp/site/; done
python3 -m pip install -q --no-deps --no-index --no-compile --target /tmp/site *.whl 2>&1 | tail -3
tar xzf fpsample-*.tar.gz && cd fpsample-*/
EXT=$(python3 -c 'import sysconfig; print(sysconfig.get_config_var("EXT_SUFFIX"))')
mkdir -p /tmp/site/fpsample && cp src/fpsample/__init__.py /tmp/site/fpsample/
g++ -O3 -std=c++17 -shared -fPIC -DVERSION_INFO=1.0.2 $(PYTHONPATH=/tmp/site python3 -m pybind11 --includes) src/lib.cpp -o /tmp/site/fpsample/_fpsample$EXT
cd "$REPO"
