#!/usr/bin/env bash
# make bench, several viewers: paper-3x3 (3x3 tiles of 1024x768, 10 renderers, 9 compositors)
# with max_viewers 4 and a synthetic skeleton, one frame-locked run for each k = 1..4 viewers,
# each viewer's gaze circling a point of its own on the model. Per k: the frame time and the
# busiest renderer's CPU time per frame (a frame's time on a wall with a node per renderer), the
# renderers' CPU summed (the frame's work), the pixels the renderers drew, and the renderer split
# chosen; each against k times the single-viewer figure of the same run (goal for k = 2: the frame
# time at most 1.6x the single viewer's).
#   tests/bench/viewers.sh [BUILD_DIR]
# Two meshes: a light one, where a frame's fixed costs (read-back, encoding, compositing) weigh,
# and a dense one, where drawing does.
#   env: METAWALL_BENCH_VIEWERS_TRIANGLES ("300000 2000000"), METAWALL_BENCH_VIEWERS_FRAMES (60),
#        METAWALL_BENCH_VIEWERS_K ("1 2 3 4": the viewer counts, 1 first),
#        METAWALL_BENCH_VIEWERS_OUT (out/bench/viewers: the runs; the figures of each mesh go
#        beside it, to viewers-TRIANGLES.json), METAWALL_BENCH_KEEP=1 (keep the runs and reuse
#        the data set). The GPU check kit (tests/gpu/check.sh) runs it with k = 1 and 2.
set -euo pipefail
build=${1:-build}
bin="$build/bin"
frames=${METAWALL_BENCH_VIEWERS_FRAMES:-60}
# shellcheck source=paper_data.sh
. "$(dirname "$0")/paper_data.sh"
counts=${METAWALL_BENCH_VIEWERS_K:-1 2 3 4}
base=${METAWALL_BENCH_VIEWERS_OUT:-out/bench/viewers}
for tri in ${METAWALL_BENCH_VIEWERS_TRIANGLES:-300000 2000000}; do
out=$base/$tri
mkdir -p "$out"
echo "== several viewers: paper-3x3 with max_viewers 4, synthetic skeleton of $tri triangles =="

wall="$out/paper-viewers.textproto"
{ cat deploy/walls/paper-3x3.textproto; echo "max_viewers: 4"; } >"$wall"
data="$out/data"
bench_data "$bin" "$wall" "$tri" "$data"

for k in $counts; do
  python3 - "$k" "$frames" >"$out/gaze-$k.csv" <<'PY'
import math, sys
k, frames = int(sys.argv[1]), int(sys.argv[2])
# Where the viewers look: the skull, the pelvis, the knees and the chest of the skeleton as the
# view below shows it, each circling 3% of the wall.
centres = [(0.45, 0.3), (0.55, 0.62), (0.62, 0.82), (0.42, 0.45)]
print("t_s,gaze_x,gaze_y,x_axis_x,x_axis_y,y_axis_x,y_axis_y,z_axis_x,z_axis_y,zoom,viewer")
for i in range(frames):
    a = 2 * math.pi * i / frames
    for v in range(k):
        cx, cy = centres[v]
        print(f"{i / 30:.4f},{cx + 0.03 * math.cos(a + v):.4f},{cy + 0.03 * math.sin(a + v):.4f},"
              f"1,0,0,-1,0.3,0.3,1.4,{v}")
PY
  t0=$(date +%s)
  "$bin/metawall-launch" --wall "$wall" --dataset "$data" --out "$out/k$k" --gaze "$out/gaze-$k.csv" \
    --no-progress --no-movie --no-images --deadline-ms 120000 --ready-timeout 300 \
    >"$out/k$k.log" 2>&1 || {
    echo "metawall-launch (k = $k) failed; the end of $out/k$k.log:"
    tail -20 "$out/k$k.log"
    exit 1
  }
  echo "k = $k: $frames frames in $(($(date +%s) - t0)) s ($(tail -1 "$out/k$k.log" | sed 's/metawall-launch: //'))"
done

python3 - "$out" "$(dirname "$base")/viewers-$tri.json" $counts <<'PY'
import json, statistics, sys
out, figures = sys.argv[1], sys.argv[2]
rows = {}
for k in map(int, sys.argv[3:]):
    frames = json.load(open(f"{out}/k{k}/stats.json"))["frames"][5:]  # past the warm-up
    med = lambda xs: statistics.median(xs) if xs else float("nan")
    split = {}
    for v, viewer in enumerate(frames[len(frames) // 2].get("viewers", [])):
        for vp in viewer["viewports"]:
            split[(v, vp["level"])] = 0
        for rid in viewer["renderers"]:
            r = next(r for r in frames[len(frames) // 2]["renderers"] if r["id"] == rid)
            split[(v, r["level"])] = split.get((v, r["level"]), 0) + 1
    rows[k] = {
        "frame_ms": med([f["frame_ms"] for f in frames if f.get("frame_ms") is not None]),
        "busiest_cpu_ms": med([f["renderer_cpu_ms_max"] for f in frames
                               if f.get("renderer_cpu_ms_max") is not None]),
        "work_cpu_ms": med([sum(r.get("cpu_ms", 0) for r in f["renderers"]) for f in frames]),
        "pixels": med([sum(r.get("pixels", 0) for r in f["renderers"]) for f in frames]),
        "degraded": sum(1 for f in frames if f["degraded"]),
        "split": split,
    }
base = rows[min(rows)]
print(f"{'k':>2} {'frame ms':>9} {'/k*1':>6} {'busiest ms':>11} {'/k*1':>6} {'work ms':>8} "
      f"{'/k*1':>6} {'pixels':>9} {'/k*1':>6}  split (viewer.level: renderers)")
for k, r in rows.items():
    ratio = lambda key: r[key] / (k * base[key]) if base[key] else float("nan")
    split = " ".join(f"{v}.{l}:{n}" for (v, l), n in sorted(r["split"].items()))
    print(f"{k:>2} {r['frame_ms']:9.1f} {ratio('frame_ms'):6.2f} {r['busiest_cpu_ms']:11.1f} "
          f"{ratio('busiest_cpu_ms'):6.2f} {r['work_cpu_ms']:8.1f} {ratio('work_cpu_ms'):6.2f} "
          f"{r['pixels']:9.0f} {ratio('pixels'):6.2f}  {split}"
          + (f"  ({r['degraded']} degraded)" if r["degraded"] else ""))
if 2 in rows:
    two = rows[2]["frame_ms"] / base["frame_ms"]
    busy = rows[2]["busiest_cpu_ms"] / base["busiest_cpu_ms"]
    print(f"two viewers: frame time {two:.2f}x the single viewer's (goal <= 1.6), the busiest "
          f"renderer's CPU {busy:.2f}x")
json.dump({str(k): {key: val for key, val in r.items() if key != "split"} for k, r in rows.items()},
          open(figures, "w"), indent=1)
PY
done
[ "${METAWALL_BENCH_KEEP:-0}" = 1 ] || rm -rf "$base"
