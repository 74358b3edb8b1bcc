#!/usr/bin/env bash
# make bench: every benchmark, each figure as a ratio to its baseline measured in the same run.
#   1. prep kernels (Google Benchmark): meshoptimizer vs OpenMesh on the same 200k mesh, ...
#   2. compositing the paper-3x3 wall (9 tiles, 10 renderers 7+2+1) against memcpy of the same
#      bytes, frames per second at 1024x768 and 1920x1080 tiles on 1 and 2 threads (goal >= 0.6)
#   3. prep end to end on a synthetic isosurface of the Visible Human's size (9,124,090 triangles)
#      for paper-3x3: total seconds (goal < 60 s) and peak memory (goal < 4 GiB).
# Results land in out/bench/.
set -euo pipefail
build=${1:-build}
out=out/bench
mkdir -p "$out"

echo "== prep kernels =="
"$build/bin/metawall_prep_bench" --benchmark_out="$out/prep_bench.json" --benchmark_out_format=json
python3 - "$out/prep_bench.json" <<'PY'
import json, sys
b = {x["name"].split("/")[0]: x for x in json.load(open(sys.argv[1]))["benchmarks"]}
mo, om = b["BM_SimplifyMeshoptimizer"]["real_time"], b["BM_SimplifyOpenMesh"]["real_time"]
print(f"simplify 200k -> 40k: meshoptimizer {mo:.0f} ms, OpenMesh {om:.0f} ms: meshoptimizer is {om/mo:.1f}x faster")
PY

echo
echo "== compositing the paper-3x3 wall =="
"$build/bin/metawall_composite_bench" --benchmark_out="$out/composite_bench.json" \
  --benchmark_out_format=json --benchmark_filter='BM_CompositeWall|BM_EncodeViewport'
python3 - "$out/composite_bench.json" <<'PY'
import json, sys
sizes = {0: "1024x768", 1: "1920x1080"}
for b in json.load(open(sys.argv[1]))["benchmarks"]:
    if not b["name"].startswith("BM_CompositeWall"):
        continue
    args = dict(kv.split(":") for kv in b["name"].split("/")[1:] if ":" in kv)
    print(f"composite {sizes[int(args['size'])]:>9} tiles, {args['threads']} thread(s), "
          f"{b.get('label', ''):>6}: {b['fps']:6.1f} wall frames/s, "
          f"{b['ratio_to_memcpy']:.2f} of memcpy's speed (goal >= 0.6)")
PY

echo
echo "== prep end to end: synthetic skeleton, 9,124,090 triangles, paper-3x3 =="
tri=${METAWALL_BENCH_TRIANGLES:-9124090}
start=$(date +%s.%N)
"$build/bin/metawall-prep" --wall deploy/walls/paper-3x3.textproto --out "$out/vh-size" --force \
  --synthetic skeleton --triangles "$tri" 2>&1 | tee "$out/prep_e2e.log"
end=$(date +%s.%N)
python3 - "$start" "$end" "$out/prep_e2e.log" <<'PY'
import re, sys
wall = float(sys.argv[2]) - float(sys.argv[1])
log = open(sys.argv[3]).read()
peak = float(re.search(r"peak memory (\d+) MiB", log).group(1))
print(f"prep end to end: {wall:.1f} s wall clock (goal < 60 s: {wall/60:.2f} of it), "
      f"peak memory {peak:.0f} MiB (goal < 4096 MiB: {peak/4096:.2f} of it)")
PY
rm -rf "$out/vh-size"

# The daemons' benchmarks, one script per part, each given the build dir. latency runs before
# launch: both use the paper-3x3 data set, which launch.sh removes when it is done.
for part in stated render latency launch launch_compact web viewers; do
  if [ -x "tests/bench/$part.sh" ]; then
    echo
    "tests/bench/$part.sh" "$build"
  fi
done
