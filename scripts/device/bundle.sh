#!/bin/bash
# Packs what the `device` image lacks for the GPU benchmarks into three parts, so each `run` call
# (64 MiB with the ~11 MB working tree) carries one: .gpu/r1 and .gpu/r2 (<= 52 MB each), .gpu/r3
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
rm -rf .gpu/bundle .gpu/r1 .gpu/r2 .gpu/r3 && mkdir -p .gpu/bundle/files .gpu/r1 .gpu/r2 .gpu/r3
(cd .gpu/bundle/files && unzip -q "$WHEELS"/warp_lang-*.whl && xz -T2 -6 -c warp/bin/warp-clang.so > ../../r3/warp-clang.so.xz && rm -rf warp/bin/warp-clang.so warp/examples)
for w in "$WHEELS"/*.whl; do case $(basename "$w") in warp_lang-*) ;; *) cp "$w" .gpu/bundle/files/ ;; esac; done
cp "$WHEELS"/fpsample-*.tar.gz .gpu/bundle/files/
cp "$INPUTS" .gpu/bundle/files/flip.npz
cp "$CLOUDS" .gpu/bundle/files/kpclouds.npz
(cd .gpu/bundle && tar cf - files | xz -T2 -6 > bundle.txz && split -b 52000000 bundle.txz part.)
mv .gpu/bundle/part.aa .gpu/r1/ && mv .gpu/bundle/part.ab .gpu/r2/
cp scripts/device/install_and_time.sh scripts/device/stub_run.py .gpu/r2/
rm -rf .gpu/bundle
du -sh .gpu/r1 .gpu/r2 .gpu/r3
