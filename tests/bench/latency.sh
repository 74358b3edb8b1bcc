#!/usr/bin/env bash
# make bench, latency part: gaze-to-photon and where the fovea was when its photons left the wall,
# with synthetic eye-tracker traces (metawall-handheld trace: fixations with drift and
# microsaccades, main-sequence saccades, pursuit, blinks; 250 Hz) played at their own times
# (metawall-launch --realtime), the stack running free. For each wall and trace seed, one run with
# the wall file's gaze prediction off (the renderers draw the newest sample) and one with it on,
# back to back, so each pair shares the machine's state:
#   demo-3x3, the demo data set: gaze-to-photon p50 / p99 (goals 50 / 80 ms)
#   paper-3x3, the 9.1M skeleton: gaze-to-photon p50 / p99 over the median frame (goals 1.5 / 2.5),
#     the share of frames whose true gaze at the swap lies inside the level-0 viewport less its
#     seam band (goal >= 99% with prediction), and the angle between the drawn gaze and the true
#     one at the swap, p50 / p99
#   tests/bench/latency.sh [BUILD_DIR]
#   env: METAWALL_BENCH_LATENCY_SEEDS ("3 5"), METAWALL_BENCH_LATENCY_DEMO_FRAMES (300),
#        METAWALL_BENCH_LATENCY_FRAMES (paper-3x3, 600), METAWALL_BENCH_TRIANGLES (9124090),
#        METAWALL_BENCH_IMAGES=1 (the compositors write their tiles; by default they scan out to
#        nothing, as a wall's display costs next to nothing)
# The paper-3x3 data set is made once in out/bench/launch/data and kept (tests/bench/launch.sh
# reuses it and removes it).
set -euo pipefail
build=${1:-build}
bin="$build/bin"
out=out/bench/latency
seeds=${METAWALL_BENCH_LATENCY_SEEDS:-3 5}
demo_frames=${METAWALL_BENCH_LATENCY_DEMO_FRAMES:-300}
paper_frames=${METAWALL_BENCH_LATENCY_FRAMES:-600}
tri=${METAWALL_BENCH_TRIANGLES:-9124090}
images=--no-images
[ "${METAWALL_BENCH_IMAGES:-0}" = 1 ] && images=
mkdir -p "$out"
echo "== gaze-to-photon and the fovea's aim: generated eye-tracker traces played in real time =="

# shellcheck source=paper_data.sh
. "$(dirname "$0")/paper_data.sh"
demo_data=data/demo-skeleton
if ! grep -qs '^version: 2$' "$demo_data/manifest.textproto"; then
  "$bin/metawall-prep" --wall deploy/walls/demo-3x3.textproto --out "$demo_data" --force \
    --synthetic skeleton --triangles 300000 --quiet
fi
paper=$(paper_data "$bin" deploy/walls/paper-3x3.textproto "$tri")

run_pair() {  # run_pair NAME WALL DATA FRAMES SEED: prediction off, then on, on the same trace
  local name=$1 wall=$2 data=$3 frames=$4 seed=$5 pred mode
  pred="$out/$name-prediction.textproto"
  { cat "$wall"; echo "gaze_prediction { enabled: true }"; } >"$pred"
  # A trace long enough for the run: the frames at a generous 0.5 s each, at least 20 s.
  "$bin/metawall-handheld" --wall "$wall" trace --out "$out/$name-$seed.csv" --seed "$seed" \
    --seconds "$(((frames / 2) > 20 ? frames / 2 : 20))"
  for mode in off on; do
    local w=$wall
    [ "$mode" = on ] && w=$pred
    "$bin/metawall-launch" --wall "$w" --dataset "$data" --out "$out/$name-$seed-$mode" \
      --gaze "$out/$name-$seed.csv" --realtime --frames "$frames" --no-progress --no-movie \
      $images --deadline-ms 120000 --ready-timeout 300 >"$out/$name-$seed-$mode.log" 2>&1 || {
      echo "metawall-launch ($name, seed $seed, prediction $mode) failed; the end of its log:"
      tail -20 "$out/$name-$seed-$mode.log"
      exit 1
    }
    rm -rf "$out/$name-$seed-$mode"/{tiles,wall}
  done
}

for seed in $seeds; do
  run_pair demo deploy/walls/demo-3x3.textproto "$demo_data" "$demo_frames" "$seed"
  run_pair paper deploy/walls/paper-3x3.textproto "$paper" "$paper_frames" "$seed"
done

python3 - "$out" $seeds <<'PY'
import json, sys
out, seeds = sys.argv[1], sys.argv[2:]

def summary(name, seed, mode):
    return json.load(open(f"{out}/{name}-{seed}-{mode}/stats.json"))["summary"]

def g2p(s):
    return s["gaze_to_photon_ms_p50"], s["gaze_to_photon_ms_p99"]

print("demo-3x3 (demo data set), gaze-to-photon p50 / p99 (goals 50 / 80 ms):")
for seed in seeds:
    for mode in ("off", "on"):
        s = summary("demo", seed, mode)
        p50, p99 = g2p(s)
        print(f"  seed {seed}, prediction {mode:>3}: {p50:6.1f} / {p99:6.1f} ms "
              f"({p50 / 50:.2f} / {p99 / 80:.2f} of the goals), median frame "
              f"{s['frame_ms_median']:.1f} ms, {s['frames']} frames")
print("paper-3x3 (9.1M skeleton), gaze-to-photon over the median frame (goals 1.5 / 2.5), "
      "true gaze at the swap inside the fovea (goal >= 99% with prediction), drawn gaze to true gaze:")
for seed in seeds:
    pair = {}
    for mode in ("off", "on"):
        s = summary("paper", seed, mode)
        p50, p99 = g2p(s)
        med = s["frame_ms_median"]
        r = s.get("realtime", {})
        pair[mode] = r
        print(f"  seed {seed}, prediction {mode:>3}: median frame {med:.1f} ms, gaze-to-photon "
              f"{p50:.1f} / {p99:.1f} ms = {p50 / med:.2f} / {p99 / med:.2f} frames; in the fovea "
              f"{100 * r['in_fovea_share']:.1f}% of {r['frames']} frames; error "
              f"{r['gaze_error_deg_p50']:.2f}° / {r['gaze_error_deg_p99']:.2f}° (p50 / p99); "
              f"{s['frames_degraded']} degraded")
    off, on = pair["off"], pair["on"]
    print(f"  seed {seed}: prediction against the newest sample: in the fovea "
          f"{100 * on['in_fovea_share']:.1f}% against {100 * off['in_fovea_share']:.1f}%, p99 error "
          f"{on['gaze_error_deg_p99'] / max(off['gaze_error_deg_p99'], 1e-9):.2f}x")
PY
