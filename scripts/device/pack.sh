#!/bin/bash
# Packing steps shared by bundle.sh and kp_bundle.sh (sourced, not run). Both lay out
# .gpu/bundle/files, split its xz tarball into exactly two parts (.gpu/r1, .gpu/r2: one per
# `run` call, 64 MiB with the working tree) and carry Warp's CPU compiler apart in .gpu/r3.

# pack_wheels WHEELS [SKIP_GLOB]: a fresh .gpu/{bundle/files,r1,r2,r3}; Warp unpacked into
# files/ (its examples and tests left out), its warp-clang.so xz'd to .gpu/r3; every other
# wheel of WHEELS but SKIP_GLOB, and the fpsample sdist (no cp312 wheel), copied to files/.
pack_wheels() {
  local wheels=$1 skip=${2:-}
  rm -rf .gpu/bundle .gpu/r1 .gpu/r2 .gpu/r3 && mkdir -p .gpu/bundle/files .gpu/r1 .gpu/r2 .gpu/r3
  (cd .gpu/bundle/files && unzip -q "$wheels"/warp_lang-*.whl && xz -T2 -6 -c warp/bin/warp-clang.so > ../../r3/warp-clang.so.xz \
    && rm -rf warp/bin/warp-clang.so warp/examples warp/tests)
  for w in "$wheels"/*.whl; do
    case $(basename "$w") in warp_lang-*) continue ;; esac
    if [ -n "$skip" ]; then case $(basename "$w") in $skip) continue ;; esac; fi
    cp "$w" .gpu/bundle/files/
  done
  cp "$wheels"/fpsample-*.tar.gz .gpu/bundle/files/
}

# pack_split: files/ as one xz tarball in two parts of at most 53 MB (.gpu/r1/part.aa,
# .gpu/r2/part.ab); fails when it needs more (a third part would never reach the machine).
pack_split() {
  (cd .gpu/bundle && tar cf - files | xz -T2 -6 > bundle.txz && split -b 53000000 bundle.txz part.)
  if [ "$(ls .gpu/bundle/part.* | wc -l)" != 2 ]; then
    echo "pack.sh: the bundle needs more than two parts: $(du -h .gpu/bundle/bundle.txz)" >&2
    return 1
  fi
  mv .gpu/bundle/part.aa .gpu/r1/ && mv .gpu/bundle/part.ab .gpu/r2/
}
