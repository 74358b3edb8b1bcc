#!/usr/bin/env bash
# The DICOM figure: metawall-prep of a 512 x 512 x 400 CT series (a synthetic head: skull shell,
# soft tissue, a spine of cylinders; 200 MB of int16 slices written by the disabled gtest
# DicomSeriesBench.DISABLED_Write512x512x400) on the paper's 3x3 wall, iso 300 HU.
# Goal: at most 60 s wall clock and 4 GiB peak memory on a 2-core machine.
#   tests/bench/dicom_prep.sh [BUILD_DIR]
set -euo pipefail
build=${1:-build}
out=$(mktemp -d /tmp/metawall-dicom-bench-XXXXXX)
trap 'rm -rf "$out"' EXIT
METAWALL_DICOM_BENCH_DIR="$out/series" "$build/bin/metawall_mesh_tests" \
  --gtest_also_run_disabled_tests --gtest_filter='DicomSeriesBench.*' >"$out/write.log"
start=$(date +%s.%N)
/usr/bin/time -v "$build/bin/metawall-prep" --volume "$out/series" --iso 300 \
  --wall deploy/walls/paper-3x3.textproto --out "$out/dataset" --force >"$out/prep.log" 2>&1
end=$(date +%s.%N)
python3 - "$start" "$end" "$out/prep.log" <<'PY'
import re, sys
wall = float(sys.argv[2]) - float(sys.argv[1])
log = open(sys.argv[3]).read()
peak = float(re.search(r"peak memory (\d+) MiB", log).group(1))
tris = re.search(r"marching cubes\s+([\d,]+) triangles", log).group(1)
print(f"DICOM 512x512x400 prep: {wall:.1f} s wall clock (goal < 60 s), peak memory {peak:.0f} MiB "
      f"(goal < 4096 MiB), {tris} triangles at iso 300")
PY
