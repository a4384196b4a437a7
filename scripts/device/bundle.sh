#!/bin/bash
# Packs what the `device` image lacks for benchmarks/hfm_speed.py into three parts of 53 MB, so
# each `run` call (64 MiB with the working tree) carries one: .gpu/q1, .gpu/q2, .gpu/q3
# (.gpu/ is git-excluded). Wheels: warp-lang 1.19, newton 1.8, pydantic(+core, annotated_types,
# typing_*), pyyaml, plyfile, tqdm, future, pybind11, pycpd; the fpsample sdist (no cp312 wheel:
# built there with g++); the benchmark's inputs (hfm_speed.py --save-inputs).
#   bash scripts/device/bundle.sh WHEEL_DIR INPUTS.npz
# Then, within 30 s of each other (a machine stays warm 30 s):
#   run carry [.gpu/q1]: mkdir -p /tmp/w && cp .gpu/q1/part.aa /tmp/w/
#   run carry [.gpu/q2]: cp .gpu/q2/part.ab /tmp/w/
#   run carry [.gpu/q3]: bash .gpu/q3/install_and_time.sh
set -e
WHEELS=$1; INPUTS=$2
rm -rf .gpu/bundle .gpu/q1 .gpu/q2 .gpu/q3 && mkdir -p .gpu/bundle/files .gpu/q1 .gpu/q2 .gpu/q3
cp "$WHEELS"/*.whl "$WHEELS"/fpsample-*.tar.gz .gpu/bundle/files/
cp "$INPUTS" .gpu/bundle/files/inputs.npz
(cd .gpu/bundle && tar cf bundle.tar files && split -b 53M bundle.tar part.)
mv .gpu/bundle/part.aa .gpu/q1/ && mv .gpu/bundle/part.ab .gpu/q2/ && mv .gpu/bundle/part.ac .gpu/q3/
cp scripts/device/install_and_time.sh scripts/device/stub_run.py .gpu/q3/
rm -rf .gpu/bundle
du -sh .gpu/q1 .gpu/q2 .gpu/q3
