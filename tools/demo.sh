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
./tools/demo_data.sh "$build" "$out/prep.log"
"$bin/metawall-prep" plan --wall "$wall" --triangles 300000 > "$out/plan.txt"
echo "plan of the pyramid and the renderers: $out/plan.txt"

"$bin/metawall-launch" --wall "$wall" --dataset "$data" --out "$out" --frames "$frames" \
  --gaze orbit --mode "$mode" --deadline-ms "${DEMO_DEADLINE_MS:-2000}"

echo
echo "== summary (from $out/stats.json; every field: the README's \"stats.json\") =="
# Each figure is followed by what it measures, its ideal value and why the default data set on
# one machine shows what it shows, so that the expected values are not read as alarms.
python3 - "$out/stats.json" <<'PY'
import json, sys
doc = json.load(open(sys.argv[1]))
s = doc["summary"]
fullres = doc.get("mode") == "fullres"
def ms(key):
    v = s.get(key)
    return "n/a" if v is None else f"{v:.1f} ms"
def why(*lines):
    for line in lines:
        print(f"      {line}")
print(f"  frames presented    {s['frames']} ({s['frames_degraded']} degraded, "
      f"{s.get('frames_off_script') or 0} of them off-script)")
why("degraded: a renderer's part was missing at the compositing deadline, a compositor did not",
    "show the frame, or the frame showed another frame's state (off_script: stated was away).",
    "Ideal 0; see missing_renderers and off_script in stats.json, and logs/.")
print(f"  median frame time   {ms('frame_ms_median')}  ({s['fps']:.1f} fps, "
      f"CV {s['frame_ms_cv']:.1%} over the run)")
why("The master compositor's swap to swap. Every daemon shares this machine's cores, so a frame",
    "costs the sum of every renderer's work, and that follows how much of the model lies in each",
    "viewport: the orbit zooms between 0.5 and 2 and takes the gaze into the wall's empty",
    "corners. A CV of tens of percent is expected here, and the first, warming-up frames count",
    "too; a flat frame time wants a node per renderer and a view that holds still.")
print(f"  gaze-to-photon      p50 {ms('gaze_to_photon_ms_p50')}, p99 {ms('gaze_to_photon_ms_p99')}")
why("From the frame's grant (the scripted gaze waits at stated for its frame) to the last",
    "compositor's scan-out. Frames are granted frames_in_flight (2 on demo-3x3) ahead, so about",
    "two frame times is the expected p50; packet_to_photon_ms in stats.json adds that wait.")
print(f"  composite (slowest) {ms('composite_ms_median')} median; render (slowest) "
      f"{ms('render_ms_median')} median")
why("Composite: the slowest compositor's depth composite of its tiles, a small part of a frame.",
    "Render: the slowest renderer's cull, draw and read-back, in wall time on shared cores",
    "(cpu_ms in stats.json is what a renderer with a node of its own would take).")
print(f"  bytes per frame     {s['bytes_per_frame']:,} renderers -> compositors (median)")
why("Only drawn pixels travel, about 8 bytes each (colour and depth): a renderer with nothing in",
    "view sends a few dozen bytes, so the figure follows how much of the wall the model covers.")
levels = s.get("levels", [])
if levels:
    print("  per level           renderers  triangles/frame (mean)  max/mean over frames")
for l in levels:
    where = ("whole wall" if fullres or l["level"] == len(levels) - 1
             else "fovea" if l["level"] == 0 else "ring")
    print(f"  level {l['level']} ({where + ')':<11} {l['renderers']:>9}  "
          f"{int(l['triangles_drawn_mean']):>22,}  {l['triangles_max_over_mean']:>20}")
if fullres:
    why("max/mean: the busiest frame's triangles over the mean frame's; 1.0 = the same load every",
        "frame. Culled to the view, the load follows how much of the model is in view (the zoom).")
elif levels:
    why("max/mean: the level's busiest frame over its mean frame; 1.0 = the same load every frame.",
        "With culling a level draws only the part of the model inside its own ring, so its load",
        "follows the view: the fovea (a ninth of this wall) holds nothing in about half of the",
        "frames, while the gaze crosses the empty wall, and its finest cut when the gaze comes",
        "back over the zoomed-in model, hence several times at level 0. (With --no-cull",
        "--lod exact every level draws its whole partition every frame: 1.0 at level 0.)",
        "stats.json's renderer_balance, the busiest renderer of a level over the level's mean",
        "in its worst frame, ideally 1.0, can reach the level's renderer count "
        f"({levels[0]['renderers']} at level 0)",
        "in a frame where one renderer alone has something in view (a single cluster at the",
        "fovea's edge): a few triangles, not an imbalance. The more a frame draws, the closer",
        "to 1.0 it is, and a level of one renderer is 1.0 by definition.")
PY
echo "  movie $out/wall.mp4, frames $out/wall/, per-frame stats $out/stats.json, logs $out/logs/"
