#!/usr/bin/env bash
# make bench, the cluster LOD on a compact mesh: the skeleton is mostly empty space, so culling
# alone already skips most of it; a compact model (the synthetic engine block, solid metal with
# fins) fills whatever viewport it lies in. paper-3x3, the gaze in each corner of the wall and at
# its centre with the model turned and zoomed, frame-locked, the same views in every run:
#   foveated with the cluster LOD against fullres with the exact LOD (the paper's baseline) and
#   against fullres with the cluster LOD (tau 0.5 everywhere); foveated exact for reference.
#   tests/bench/launch_compact.sh [BUILD_DIR]
#   env: METAWALL_BENCH_COMPACT_TRIANGLES (3300000), METAWALL_BENCH_KEEP=1 (keep the data set)
set -euo pipefail
build=${1:-build}
bin="$build/bin"
wall=deploy/walls/paper-3x3.textproto
out=out/bench/compact
tri=${METAWALL_BENCH_COMPACT_TRIANGLES:-3300000}
mkdir -p "$out"
echo "== the cluster LOD on a compact mesh: paper-3x3, synthetic engine of $tri triangles =="
data="$out/data"
# shellcheck source=paper_data.sh
. "$(dirname "$0")/paper_data.sh"
bench_data "$bin" "$wall" "$tri" "$data" engine
# Corners and centre, each with a turn and three zooms: 15 views.
python3 - "$out/gaze.csv" <<'PY'
import math, sys
with open(sys.argv[1], "w") as f:
    f.write("t_s,gaze_x,gaze_y,x_axis_x,x_axis_y,y_axis_x,y_axis_y,z_axis_x,z_axis_y,zoom\n")
    i = 0
    for gx, gy in ((0.12, 0.12), (0.88, 0.12), (0.88, 0.88), (0.12, 0.88), (0.5, 0.5)):
        for zoom, a in ((0.7, 0.4), (1.2, 1.3), (2.0, 2.2)):
            c, s = math.cos(a), math.sin(a)
            f.write(f"{0.05 * i:.3f},{gx},{gy},{c},{s},{-s * 0.6},{c * 0.6},0.4,0.6,{zoom}\n")
            i += 1
PY
frames=15
launch() {  # launch NAME MODE LOD
  "$bin/metawall-launch" --wall "$wall" --dataset "$data" --out "$out/$1" --mode "$2" \
    --lod "$3" --frames "$frames" --gaze "$out/gaze.csv" --no-progress --no-movie --no-images \
    --deadline-ms 120000 --ready-timeout 300 >"$out/$1.log" 2>&1 || {
    echo "metawall-launch ($1) failed; the end of $out/$1.log:"
    tail -20 "$out/$1.log"
    exit 1
  }
  echo "  $1: $(tail -1 "$out/$1.log" | sed 's/metawall-launch: //')"
}
launch fullres_exact fullres exact
launch foveated foveated cluster
launch fullres_cluster fullres cluster
launch foveated_exact foveated exact
python3 - "$out" <<'PY'
import json, statistics, sys
def med(name):
    s = json.load(open(f"{sys.argv[1]}/{name}/stats.json"))
    # Frame 1 has no frame time, frame 2 fills the pipeline.
    return statistics.median(f["frame_ms"] for f in s["frames"][2:] if f.get("frame_ms"))
fe, fc, ve, vc = (med(n) for n in ("fullres_exact", "fullres_cluster", "foveated_exact", "foveated"))
print(f"(LOD b, compact) foveated cluster median {vc:.1f} ms: {fe / vc:.2f}x faster than fullres "
      f"exact ({fe:.1f} ms, goal >= 8x), {fc / vc:.2f}x than fullres cluster ({fc:.1f} ms), "
      f"{ve / vc:.2f}x than foveated exact ({ve:.1f} ms)")
# A frame-locked run of 15 different views: a frame's time between swaps also holds the waits of
# the pipeline, so the renderers' CPU time summed per frame (the frame's work) is given too.
def work(name):
    s = json.load(open(f"{sys.argv[1]}/{name}/stats.json"))
    return statistics.median(sum(r.get("cpu_ms", 0) for r in f["renderers"])
                             for f in s["frames"][2:])
we, wc, wve, wvc = (work(n) for n in ("fullres_exact", "fullres_cluster", "foveated_exact",
                                      "foveated"))
print(f"    the renderers' CPU time per frame, summed (median): foveated cluster {wvc:.1f} ms, "
      f"{we / wvc:.2f}x less than fullres exact ({we:.1f} ms), {wc / wvc:.2f}x than fullres "
      f"cluster ({wc:.1f} ms), {wve / wvc:.2f}x than foveated exact ({wve:.1f} ms)")
PY
if [ "${METAWALL_BENCH_KEEP:-0}" != 1 ]; then rm -rf "$data"; fi
