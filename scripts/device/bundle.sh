#!/bin/bash
# Packs what the `device` image lacks for the GPU benchmarks into three parts, so each `run` call
# (64 MiB with the ~11 MB working tree) carries one: .gpu/r1 and .gpu/r2 (<= 53 MB each; scripts/device/pack.sh), .gpu/r3
# (Warp's CPU compiler, warp-clang.so, xz: ~20 MB; Newton 1.8 builds a model with CPU kernels:
# colouring, vertex adjacency). .gpu/ must be git-excluded (.git/info/exclude), or the working
# tree carries it. Wheels: warp-lang 1.19 (unpacked), newton 1.8, pydantic(+core, annotated_types,
# typing_*), pyyaml, plyfile, tqdm, future, pybind11, pycpd, pygeodesic (cp312, e.g. `pip download
# --no-deps --only-binary=:all: --python-version 3.12 --platform manylinux2014_x86_64 ...`); the
# fpsample sdist (no cp312 wheel: built there with g++); the inputs of benchmarks/hfm_speed.py
# (--save-inputs) and of benchmarks/keypoint_retrain.py (--save).
#   bash scripts/device/bundle.sh WHEEL_DIR HFM_INPUTS.npz KP_CLOUDS.npz
# Then, each within 30 s of the last (a machine stays warm 30 s):
#   run carry [.gpu/r3]: mkdir -p /tmp/w && cp .gpu/r3/warp-clang.so.xz /tmp/w/
#   run carry [.gpu/r1]: cp .gpu/r1/part.aa /tmp/w/
#   run carry [.gpu/r2]: bash .gpu/r2/install_and_time.sh
set -e
WHEELS=$1; INPUTS=$2; CLOUDS=$3
. "$(dirname "$0")/pack.sh"
pack_wheels "$WHEELS"
cp "$INPUTS" .gpu/bundle/files/flip.npz
cp "$CLOUDS" .gpu/bundle/files/kpclouds.npz
pack_split
cp scripts/device/install_and_time.sh scripts/device/stub_run.py .gpu/r2/
rm -rf .gpu/bundle
du -sh .gpu/r1 .gpu/r2 .gpu/r3
