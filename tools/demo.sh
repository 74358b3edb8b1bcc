#!/usr/bin/env bash
# make demo (after deploy/install-deps.sh and the build): the whole stack on this machine.
# Builds the default data set once (a 300k-triangle synthetic skeleton for the demo-3x3 wall),
# then metawall-launch runs stated, 6 renderers, 3 compositors and a handheld on loopback for a
# 120-frame orbit with the gaze wandering over the wall, and leaves in out/demo/:
#   wall.mp4  wall/frame_NNNNN.png  stats.json  tiles/  logs/  plan.txt
# DEMO_FRAMES=N changes the length; DEMO_MODE=fullres runs the full-resolution baseline.
# The compositing deadline is 2 s rather than the wall's 500 ms (DEMO_DEADLINE_MS): on Mesa's
# llvmpipe a renderer's first frames (shader compilation, first uploads) take longer than that,
# and the demo's first frames should show the model, not a degraded wall.
set -euo pipefail
build=${1:-build}
bin="$build/bin"
wall=deploy/walls/demo-3x3.textproto
data=data/demo-skeleton
out=out/demo
frames=${DEMO_FRAMES:-120}
mode=${DEMO_MODE:-foveated}
mkdir -p "$out"

echo "== metawall demo: wall demo-3x3 (3x3 tiles of 320x240), $frames-frame orbit, $mode =="
# A data set from an older build (manifest version 1: no cluster LOD hierarchy) is rebuilt.
if [ -f "$data/manifest.textproto" ] && grep -q '^version: 2$' "$data/manifest.textproto"; then
  echo "data set $data exists (delete it to rebuild)"
else
  "$bin/metawall-prep" --wall "$wall" --out "$data" --force --synthetic skeleton \
    --triangles 300000 2>&1 | tee "$out/prep.log"
fi
"$bin/metawall-prep" plan --wall "$wall" --triangles 300000 > "$out/plan.txt"
echo "plan of the pyramid and the renderers: $out/plan.txt"

"$bin/metawall-launch" --wall "$wall" --dataset "$data" --out "$out" --frames "$frames" \
  --gaze orbit --mode "$mode" --deadline-ms "${DEMO_DEADLINE_MS:-2000}"

echo
echo "== summary (from $out/stats.json) =="
python3 - "$out/stats.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))["summary"]
def ms(key):
    v = s.get(key)
    return "n/a" if v is None else f"{v:.1f} ms"
print(f"  frames              {s['frames']} ({s['frames_degraded']} degraded)")
print(f"  median frame time   {ms('frame_ms_median')}  ({s['fps']:.1f} fps, CV {s['frame_ms_cv']:.1%})")
print(f"  gaze-to-photon      p50 {ms('gaze_to_photon_ms_p50')}, p99 {ms('gaze_to_photon_ms_p99')}")
print(f"  composite (slowest) {ms('composite_ms_median')} median; render (slowest) {ms('render_ms_median')}")
print(f"  bytes per frame     {s['bytes_per_frame']:,} renderers -> compositors")
for l in s.get("levels", []):
    print(f"  level {l['level']}: {l['renderers']} renderer(s), {int(l['triangles_drawn_mean']):,} "
          f"triangles/frame, max/mean over frames {l['triangles_max_over_mean']}")
PY
echo "  movie $out/wall.mp4, frames $out/wall/, per-frame stats $out/stats.json, logs $out/logs/"
