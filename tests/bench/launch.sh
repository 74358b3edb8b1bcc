#!/usr/bin/env bash
# make bench, launch part: end-to-end figures of the whole stack on paper-3x3
# (3x3 tiles of 1024x768, 10 renderers 7/2/1, 9 compositors) with a synthetic skeleton of the
# Visible Human's size (9,124,090 triangles), one run of each mode through metawall-launch:
#   (a) frame time, foveated against the --mode fullres baseline (goal: foveated >= 6x faster)
#   (b) flatness over the orbit: CV of frame time (goal <= 5%), per level max/mean triangles
#       drawn (goal <= 1.05) -- culled, and without culling as the paper measured (a third run,
#       METAWALL_BENCH_NOCULL_FRAMES frames, default 120)
#   (c) gaze-to-photon latency p50 / p99 (packet's arrival at stated to its frame's swap)
#   (d) bytes per frame renderers -> compositors, against the baseline
# and the cluster LOD's figures (LOD a-e): flatness of the cluster LOD over the orbit, foveated
# against fullres with exact and with cluster LOD, the governor at half the exact LOD's median,
# gaze-to-photon p99 over p50.
# The orbit is 720 frames; on a slow machine (2 cores, llvmpipe) the foveated run is cut to as
# many orbit frames as fit METAWALL_BENCH_BUDGET_S seconds (default 480), measured by a short
# probe run first, and says so; the baseline runs METAWALL_BENCH_BASELINE_FRAMES frames (default
# 40, in two halves of the same views, one before the foveated run and one after it) and the
# unculled run METAWALL_BENCH_NOCULL_FRAMES (120), each sampling the foveated run's stretch of the
# orbit evenly (metawall-launch --orbit-stride). Besides frame times, each
# renderer's CPU time per frame (stats.json cpu_ms): summed, the work of a frame whatever the
# scheduling; the busiest one, a frame's time on a wall with a node per renderer.
#   tests/bench/launch.sh [BUILD_DIR]
#   env: METAWALL_BENCH_TRIANGLES (9124090), METAWALL_BENCH_FRAMES (auto), _BASELINE_FRAMES,
#        _BUDGET_S, METAWALL_BENCH_KEEP=1 (keep out/bench/launch/ and reuse its data set),
#        METAWALL_BENCH_IMAGES=1 (the compositors write their tiles, as by default)
set -euo pipefail
build=${1:-build}
bin="$build/bin"
wall=deploy/walls/paper-3x3.textproto
out=out/bench/launch
tri=${METAWALL_BENCH_TRIANGLES:-9124090}
budget=${METAWALL_BENCH_BUDGET_S:-480}
baseline_frames=${METAWALL_BENCH_BASELINE_FRAMES:-40}
mkdir -p "$out"
echo "== the whole stack end to end: paper-3x3, synthetic skeleton of $tri triangles =="

# shellcheck source=paper_data.sh
. "$(dirname "$0")/paper_data.sh"
data=$(paper_data "$bin" "$wall" "$tri")

# The compositors scan out to nothing (--no-images): a wall's display costs next to nothing, a PNG
# encoder per tile per frame costs about an eighth of the foveated CPU here and would weigh on
# both modes alike. METAWALL_BENCH_IMAGES=1 writes the tiles as metawall-launch does by default.
images=--no-images
[ "${METAWALL_BENCH_IMAGES:-0}" = 1 ] && images=
launch() {  # launch NAME MODE FRAMES [metawall-launch flags...]
  local t0 t1
  t0=$(date +%s.%N)
  "$bin/metawall-launch" --wall "${WALL:-$wall}" --dataset "$data" --out "$out/$1" --mode "$2" \
    --frames "$3" --gaze "${GAZE:-orbit}" --no-progress --no-movie $images --deadline-ms 120000 \
    --ready-timeout 300 "${@:4}" >"$out/$1.log" 2>&1 || {
    echo "metawall-launch ($1) failed; the end of $out/$1.log:"
    tail -20 "$out/$1.log"
    exit 1
  }
  t1=$(date +%s.%N)
  python3 -c "print(f'{\"$1\":>9}: {$3} frames in {$t1 - $t0:.0f} s ($(tail -1 "$out/$1.log" | sed 's/metawall-launch: //'))')"
}

frames=${METAWALL_BENCH_FRAMES:-auto}
if [ "$frames" = auto ]; then
  launch probe foveated 12
  frames=$(python3 - "$out/probe/stats.json" "$budget" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
# Skip the first frames (start-up); the median of the rest, with a margin of 30%.
ms = [f["frame_ms"] for f in s["frames"][4:] if f.get("frame_ms")]
ms.sort()
med = ms[len(ms) // 2] if ms else 1000.0
print(max(30, min(720, int(float(sys.argv[2]) * 1000 / (1.3 * med)))))
PY
)
  if [ "$frames" -lt 720 ]; then
    echo "the probe's frames take too long for the whole 720-frame orbit in ${budget} s here:" \
      "the foveated run covers its first $frames frames (METAWALL_BENCH_FRAMES=720 for all)"
  fi
fi
[ "$baseline_frames" -gt "$frames" ] && baseline_frames=$frames
nocull_frames=${METAWALL_BENCH_NOCULL_FRAMES:-120}
[ "$nocull_frames" -gt "$frames" ] && nocull_frames=$frames
# The shorter runs sample the foveated run's stretch of the orbit evenly (--orbit-stride): frame
# i of the baseline shows orbit frame i * stride, as frame i * stride + 1 of the foveated run does.
# The baseline runs in two halves, one before the foveated run and one after it, the same views
# each time: this shared machine's speed drifts over minutes, and a baseline on one side only
# would carry that drift into the ratio.
half=$(((baseline_frames + 1) / 2))
baseline_stride=$((frames / half))
nocull_stride=$((frames / nocull_frames))
# The baseline is the paper's: every renderer draws its share of the full mesh, exact LOD.
launch fullres fullres "$half" --orbit-stride "$baseline_stride" --lod exact
launch foveated foveated "$frames"
launch fullres2 fullres "$half" --orbit-stride "$baseline_stride" --lod exact
# tau alone, without the triangle budget (max_triangles_per_px at its largest): what the budget
# takes off the frames where a viewport holds much of the model.
{ cat "$wall"; echo "max_triangles_per_px: 64"; } >"$out/paper-uncapped.textproto"
WALL="$out/paper-uncapped.textproto" launch uncapped foveated "$frames"
# The paper's flat timings were measured with every renderer drawing its whole partition of the
# exact LODs: the same orbit without culling (fewer frames: each draws every triangle it has).
launch nocull foveated "$nocull_frames" --no-cull --orbit-stride "$nocull_stride" --lod exact
# The cluster LOD against the discrete one on the same views, and fullres with the cluster LOD
# at the fovea's tau everywhere.
launch exact foveated "$nocull_frames" --orbit-stride "$nocull_stride" --lod exact
launch fullres_cluster fullres "$half" --orbit-stride "$baseline_stride" --lod cluster
# The governor at half the exact LOD's median frame time.
target=$(python3 -c "import json,statistics as s; f=json.load(open('$out/exact/stats.json'))['frames'][5:]; print(round(s.median([x['frame_ms'] for x in f if x.get('frame_ms')])/2, 1))")
launch governor foveated "$nocull_frames" --orbit-stride "$nocull_stride" --lod cluster --target-ms "$target"
# The governor's answer to steps in load (zoom 2 -> 0.5 -> 2), at a target halfway between the
# two loads' frame times without it.
step_frames=${METAWALL_BENCH_STEP_FRAMES:-48}
python3 tests/bench/governor_step.py script "$out/step.csv" "$step_frames"
GAZE="$out/step.csv" launch step_free foveated $((3 * step_frames)) --lod cluster
step_target=$(python3 tests/bench/governor_step.py target "$out/step_free/stats.json" "$step_frames")
GAZE="$out/step.csv" launch step foveated $((3 * step_frames)) --lod cluster \
  --target-ms "$step_target"
# The fovea's pixels against the exact full-resolution frame: both with images, the same views.
quality_frames=${METAWALL_BENCH_QUALITY_FRAMES:-8}
quality_stride=$((720 / quality_frames))
images_saved=$images
images=
launch quality_fov foveated "$quality_frames" --orbit-stride "$quality_stride" --lod cluster
launch quality_full fullres "$quality_frames" --orbit-stride "$quality_stride" --lod exact
images=$images_saved

python3 - "$out/foveated/stats.json" "$out/fullres/stats.json" "$out/fullres2/stats.json" \
  "$out/nocull/stats.json" "$baseline_stride" <<'PY'
import json, statistics, sys
fov = json.load(open(sys.argv[1]))
before, after = json.load(open(sys.argv[2])), json.load(open(sys.argv[3]))
nocull = json.load(open(sys.argv[4]))
baseline_stride = int(sys.argv[5])
warm = 5  # frames at the start that include loading and the pipeline filling
warm_base = 2  # the baseline's halves: frame 1 has no frame time, frame 2 fills the pipeline
# The baseline: both halves' frames after their start.
full = {"frames": before["frames"][warm_base:] + after["frames"][warm_base:]}

def frame_ms(s, first=0, last=None):
    return [f["frame_ms"] for f in s["frames"][first:last] if f.get("frame_ms") is not None]

def median(v):
    return statistics.median(v) if v else float("nan")

def cv(v):
    return statistics.pstdev(v) / statistics.mean(v) if len(v) > 1 else float("nan")

def pct(v, p):
    v = sorted(v)
    return v[max(0, min(len(v) - 1, int(-(-p * len(v) // 1)) - 1))] if v else float("nan")

nf, nb = len(fov["frames"]), len(before["frames"])
print(f"foveated: {nf} frames of the orbit; fullres baseline: {nb} frames sampling the same "
      f"stretch (every {baseline_stride}th), run before and again after it (medians "
      f"{median(frame_ms(before, warm_base)):.1f} and {median(frame_ms(after, warm_base)):.1f} ms); "
      f"degraded {fov['summary']['frames_degraded']} / "
      f"{before['summary']['frames_degraded'] + after['summary']['frames_degraded']}")

# (a) frame time; and the renderers' CPU time per frame, summed (the work a frame takes, which
# the scheduling of 19 processes on this machine's cores does not move).
def cpu_total(f):
    return sum(r.get("cpu_ms", 0) for r in f["renderers"])
fm, bm = median(frame_ms(fov, warm)), median(frame_ms(full))
# The foveated run's frames that show the baseline's views (orbit frame i * stride).
same = [f for f in fov["frames"] if (f["number"] - 1) % baseline_stride == 0][warm_base:nb]
fm_same = median([f["frame_ms"] for f in same if f.get("frame_ms") is not None])
print(f"(a) frame time: foveated median {fm:.1f} ms, fullres median {bm:.1f} ms: "
      f"foveated {bm / fm:.2f}x faster (goal >= 6x: {bm / fm / 6:.2f} of it); "
      f"over the baseline's views only: {bm / fm_same:.2f}x")
fc = median([cpu_total(f) for f in fov["frames"][warm:]])
bc = median([cpu_total(f) for f in full["frames"]])
fc_same = median([cpu_total(f) for f in same])
print(f"    renderers' CPU time per frame, summed: foveated median {fc:.1f} ms, fullres "
      f"{bc:.1f} ms: {bc / fc:.2f}x less (over the baseline's views: {bc / fc_same:.2f}x)")

# (b) flatness. Over frames: the CV of frame time and, per level, the triangles the level drew
# per frame, max over mean. Within a frame: the busiest renderer of a level over the level's
# mean, weighted by work (sum over frames of the max / sum of the means): the paper's balance,
# which the round-robin dealing of clusters gives wherever the viewer looks.
def flatness(name, s):
    steady = frame_ms(s, warm)
    print(f"(b) flatness, {name}: CV of frame time {100 * cv(steady):.1f}% over {len(steady)} "
          f"frames after the first {warm} (goal <= 5%: {cv(steady) / 0.05:.2f} of it)")
    # A wall has a node per renderer: its frame takes as long as the busiest renderer's work.
    busiest = [f["renderer_cpu_ms_max"] for f in s["frames"][warm:]
               if f.get("renderer_cpu_ms_max") is not None]
    print(f"    with a node per renderer (the frame's busiest renderer, its CPU time): median "
          f"{median(busiest):.1f} ms, CV {100 * cv(busiest):.1f}% (goal <= 5%: "
          f"{cv(busiest) / 0.05:.2f} of it)")
    # What bounds a geometry-bound GPU node's frame: the busiest renderer's triangles (a count,
    # not a time; llvmpipe's time also follows where the triangles land).
    most = [max(r["triangles_drawn"] for r in f["renderers"]) for f in s["frames"][warm:]
            if f["renderers"]]
    print(f"    the busiest renderer's triangles per frame: mean {statistics.mean(most):,.0f}, "
          f"CV {100 * cv(most):.1f}%")
    for lv in s["summary"]["levels"]:
        per_frame, smax, smean, cpu = [], 0.0, 0.0, []
        for f in s["frames"][warm:]:
            t = [r["triangles_drawn"] for r in f["renderers"] if r["level"] == lv["level"]]
            if not t:
                continue
            cpu.append(max(r.get("cpu_ms", 0) for r in f["renderers"] if r["level"] == lv["level"]))
            per_frame.append(sum(t))
            smax += max(t)
            smean += statistics.mean(t)
        mean = statistics.mean(per_frame) if per_frame else 0
        mom = max(per_frame) / mean if mean > 0 else float("nan")
        bal = smax / smean if smean > 0 else float("nan")
        print(f"    level {lv['level']} ({lv['renderers']} renderers): triangles per frame mean "
              f"{mean:,.0f}, max/mean over frames {mom:.3f} (goal <= 1.05: {mom / 1.05:.2f} of "
              f"it); busiest renderer over the level's mean {bal:.3f} (goal <= 1.05); its CPU "
              f"time per frame median {median(cpu):.1f} ms, max {max(cpu):.1f} ms")

flatness("culled (the product)", fov)
flatness("without culling (the paper's method)", nocull)
nm = median(frame_ms(nocull, warm))
print(f"    without culling the median frame is {nm:.1f} ms: {nm / fm:.2f}x the culled one, "
      f"{bm / nm:.2f}x faster than fullres")

# (c) latency
def lat(s, key="gaze_to_photon_ms"):
    return [f[key] for f in s["frames"][warm:] if f.get(key) is not None]
g = lat(fov)
gb = [f["gaze_to_photon_ms"] for f in full["frames"] if f.get("gaze_to_photon_ms") is not None]
print(f"(c) gaze-to-photon (packet's effect at stated to its frame's swap): foveated p50 "
      f"{pct(g, 0.5):.0f} ms, p99 {pct(g, 0.99):.0f} ms; fullres p50 {pct(gb, 0.5):.0f} ms, "
      f"p99 {pct(gb, 0.99):.0f} ms (foveated p50 {pct(gb, 0.5) / pct(g, 0.5):.2f}x lower)")

# The cluster LOD (the foveated run) against the discrete LODs and against fullres at tau 0.5.
exact = json.load(open(sys.argv[1].replace("/foveated/", "/exact/")))
fcl = json.load(open(sys.argv[1].replace("/foveated/", "/fullres_cluster/")))
gov = json.load(open(sys.argv[1].replace("/foveated/", "/governor/")))
steady = sorted(frame_ms(fov, warm))
fmed = median(steady)
busiest = [f["renderer_cpu_ms_max"] for f in fov["frames"][warm:] if f.get("renderer_cpu_ms_max")]
print(f"(LOD a) cluster LOD over the orbit: frame time p99/median {pct(steady, 0.99) / fmed:.2f} "
      f"(goal <= 1.3), slowest/median {steady[-1] / fmed:.2f} (goal <= 2), CV {100 * cv(steady):.1f}%; "
      f"busiest renderer's CPU time CV {100 * cv(busiest):.1f}% (goal <= 10%)")
unc = json.load(open(sys.argv[1].replace("/foveated/", "/uncapped/")))
us = sorted(frame_ms(unc, warm))
ub = [f["renderer_cpu_ms_max"] for f in unc["frames"][warm:] if f.get("renderer_cpu_ms_max")]
print(f"        without the triangle budget (tau alone): p99/median {pct(us, 0.99) / median(us):.2f}, "
      f"slowest/median {us[-1] / median(us):.2f}, busiest renderer's CPU time CV "
      f"{100 * cv(ub):.1f}%; median frame {median(us):.1f} ms against {fmed:.1f} ms with it")
# Where the orbit's gaze leaves the fovea without the model, a frame costs the periphery alone.
empty = sum(1 for f in fov["frames"][warm:]
            if sum(r["triangles_drawn"] for r in f["renderers"] if r["level"] == 0) == 0)
print(f"        frames whose fovea holds nothing of the model: {empty} of "
      f"{len(fov['frames'][warm:])}")
em = median(frame_ms(exact, warm_base))
cm = median(frame_ms(fcl, warm_base))
print(f"(LOD b) foveated cluster median {fmed:.1f} ms against fullres exact {bm:.1f} ms: "
      f"{bm / fmed:.2f}x (goal >= 8x); against fullres cluster (tau 0.5 everywhere) {cm:.1f} ms: "
      f"{cm / fmed:.2f}x; foveated exact {em:.1f} ms: {em / fmed:.2f}x")
gt = [f["frame_ms"] for f in gov["frames"][warm:] if f.get("frame_ms")]
target = em / 2
changes = gov["summary"].get("quality_changes")
print(f"(LOD d) governor at {target:.1f} ms (half the exact LOD's median): p95 frame "
      f"{pct(gt, 0.95):.1f} ms = {pct(gt, 0.95) / target:.2f}x the target (goal <= 1.1), "
      f"median {median(gt):.1f} ms, {changes} quality changes over {len(gov['frames'])} frames")
gl = lat(fov)
print(f"(LOD e) gaze-to-photon, cluster LOD: p99/p50 {pct(gl, 0.99) / pct(gl, 0.5):.2f} (goal <= 2)")

# (d) bytes per frame
def bytes_pf(frames):
    return median([sum(r["bytes_sent"] for r in f["renderers"]) for f in frames])
bf, bb = bytes_pf(fov["frames"][warm:]), bytes_pf(full["frames"])
print(f"(d) bytes per frame renderers -> compositors: foveated {bf / 1e6:.2f} MB, fullres "
      f"{bb / 1e6:.2f} MB: {bb / bf:.1f}x fewer")
PY

python3 tests/bench/governor_step.py analyse "$out/step/stats.json" "$step_frames" "$step_target"
python3 tests/bench/fovea_quality.py "$out/quality_fov" "$out/quality_full" \
  --band "$(sed -n 's/^border_band_px: *\([0-9]*\).*/\1/p' "$wall")"

# The runs side by side in one picture, one column each, in the order they ran (the probe only
# sizes the others). A missing matplotlib costs the picture, not the bench.
plot_args=()
for run in fullres foveated fullres2 uncapped nocull exact fullres_cluster governor step_free step; do
  [ -f "$out/$run/stats.json" ] || continue
  case $run in
    fullres) label="fullres (before)" ;;
    fullres2) label="fullres (after)" ;;
    uncapped) label="foveated, no triangle budget" ;;
    nocull) label="foveated, no culling" ;;
    exact) label="foveated, exact LOD" ;;
    fullres_cluster) label="fullres, cluster LOD" ;;
    governor) label="foveated, governor" ;;
    step_free) label="zoom steps, no governor" ;;
    step) label="zoom steps, governor" ;;
    *) label=$run ;;
  esac
  plot_args+=("$out/$run/stats.json" --label "$label")
done
if [ ${#plot_args[@]} -gt 0 ]; then
  if python3 tools/launch/plot_frames.py --out "$out/frames.png" "${plot_args[@]}" \
    2>"$out/frames.log"; then
    echo "frames: $out/frames.png (frame time, busiest renderer, triangles per level; the runs" \
      "side by side)"
  else
    echo "frames: no $out/frames.png: $(tail -1 "$out/frames.log")"
  fi
fi
if [ "${METAWALL_BENCH_KEEP:-0}" != 1 ]; then
  rm -rf "$out/probe" "$out"/{foveated,fullres,fullres2,uncapped,nocull,exact,fullres_cluster,governor,step_free,step}/{tiles,wall} \
    "$out"/quality_{fov,full} "$data"
fi
