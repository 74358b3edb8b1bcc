#!/usr/bin/env bash
# make bench, render part: triangles per second, cull ratio, readback and encode time per frame
# for one renderer of each level of the paper-3x3 pyramid (1.5M-triangle synthetic skeleton),
# each culled render against the same partition drawn unculled in the same run.
#   tests/bench/render.sh [BUILD_DIR]   (METAWALL_BENCH_RENDER_TRIANGLES, _FRAMES override)
set -euo pipefail
build=${1:-build}
mkdir -p out/bench
echo "== rendering one partition per level (paper-3x3, llvmpipe or the GPU's EGL device) =="
"$build/bin/metawall_render_bench" out/bench/render_bench.json
