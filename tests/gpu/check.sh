#!/usr/bin/env bash
# The GPU check kit (tests/gpu/README.md): on a GPU machine, in one call of at most 8 minutes,
#   1. the machine: GPU name and driver (nvidia-smi), kernel, cores
#   2. the EGL devices the vendor's driver offers (metawall_egl_devices) and the GL context a
#      renderer gets (metawall-renderd's start-up line)
#   3. the render bench, short (tests/bench/render_bench.cpp: one renderer per pyramid level)
#   4. the end-to-end bench, short (as tests/bench/launch.sh, on paper-3x3): a synthetic skeleton
#      made here with the bundled metawall-prep, then metawall-launch runs fullres and foveated,
#      each with the exact and the cluster LOD: frame times, foveated against fullres, frame-time
#      CV, gaze-to-photon, bytes per frame
#   5. several viewers, short (tests/bench/viewers.sh with k = 1 and 2, paper-3x3 with
#      max_viewers 4): the frame time and the busiest renderer's time with two viewers against one
# and every figure, with its unit, in OUT/gpu-check.json (the raw JSON of each step beside it).
#   tests/gpu/check.sh [--local] [--out DIR] [--bundle DIR]
#   --local       this machine's Mesa (llvmpipe) instead of a GPU, smaller sizes (~3 minutes)
#   --out DIR     where the results go (default out/gpu-check)
#   --bundle DIR  what tests/gpu/bundle.sh made (default tests/gpu/bundle)
#   env: METAWALL_GPU_CHECK_QUICK=1 (tiny sizes: the kit's ctest), METAWALL_GPU_CHECK_BUDGET_S
#        (the whole run's seconds; default 460, --local 200, quick 120),
#        METAWALL_GPU_CHECK_TRIANGLES (the data set's triangles)
# Each step runs under `timeout` within what is left of the budget; a step that fails or runs out
# of time is recorded as such in the JSON (its figures are then missing) and the others still run.
# Exit status: 0 when every step succeeded, 1 when one failed, 2 on a bad command line.
set -euo pipefail

local_mode=0
out=out/gpu-check
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/../.." && pwd)
bundle=$here/bundle
while [ $# -gt 0 ]; do
  case $1 in
    --local) local_mode=1 ;;
    --out) out=${2:?--out needs a directory}; shift ;;
    --bundle) bundle=${2:?--bundle needs a directory}; shift ;;
    -h | --help) sed -n '2,23p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "check.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
  shift
done
quick=${METAWALL_GPU_CHECK_QUICK:-0}
mkdir -p "$out"
out=$(cd "$out" && pwd)
bundle=$(cd "$bundle" && pwd)
cd "$root"
t_start=$(date +%s)

# Sizes: data set triangles, render bench triangles and frames, frames of each launch run.
# And the several viewers' data set's triangles and frames per run.
if [ "$quick" = 1 ]; then
  tri=60000 rb_tri=60000 rb_frames=2 f_fov=12 f_full=6 f_exact=6 budget=120
  v_tri=60000 v_frames=10
elif [ "$local_mode" = 1 ]; then
  tri=1500000 rb_tri=1000000 rb_frames=5 f_fov=60 f_full=12 f_exact=24 budget=200
  v_tri=300000 v_frames=30
else
  tri=9124090 rb_tri=1500000 rb_frames=10 f_fov=240 f_full=40 f_exact=120 budget=460
  v_tri=2000000 v_frames=60
fi
tri=${METAWALL_GPU_CHECK_TRIANGLES:-$tri}
budget=${METAWALL_GPU_CHECK_BUDGET_S:-$budget}
deadline=$((t_start + budget))

work=$(mktemp -d "${TMPDIR:-/tmp}/metawall-gpu-check.XXXXXX")
trap 'rm -rf "$work"' EXIT
mkdir -p "$out/logs"
steps="$out/steps.tsv"
: >"$steps"

# run_step NAME WANT_S CMD...: CMD under timeout (WANT_S, or what is left of the budget less a
# margin for the summary); its status and seconds go to steps.tsv. Returns CMD's status.
run_step() {
  local name=$1 want=$2 left t0 rc=0 status
  shift 2
  left=$((deadline - $(date +%s) - 8))
  [ "$want" -gt "$left" ] && want=$left
  if [ "$want" -lt 3 ]; then
    printf '%s\tskipped\t0\tno time left in the %s s budget\n' "$name" "$budget" >>"$steps"
    echo "check.sh: $name skipped: no time left" >&2
    return 1
  fi
  t0=$(date +%s.%N)
  timeout -k 5 "$want" "$@" || rc=$?
  case $rc in
    0) status=ok ;;
    124 | 137) status=timeout ;;
    *) status=failed ;;
  esac
  printf '%s\t%s\t%s\texit %s, limit %s s\n' "$name" "$status" \
    "$(python3 -c "print(round($(date +%s.%N) - $t0, 2))")" "$rc" "$want" >>"$steps"
  echo "check.sh: $name: $status" >&2
  return "$rc"
}

# The bundle's programs and libraries: bundle.tar.xz unpacked here, or bin/ and lib/ as they are.
bin=$bundle/bin
libdir=$bundle/lib
if [ -f "$bundle/bundle.tar.xz" ]; then
  mkdir -p "$work/bundle"
  if command -v xz >/dev/null; then
    tar -xJf "$bundle/bundle.tar.xz" -C "$work/bundle"
  else
    python3 -c 'import sys, tarfile; tarfile.open(sys.argv[1]).extractall(sys.argv[2])' \
      "$bundle/bundle.tar.xz" "$work/bundle"
  fi
  bin=$work/bundle/bin
  libdir=$work/bundle/lib
fi
[ -x "$bin/metawall-launch" ] || { echo "check.sh: no bundle in $bundle (tests/gpu/bundle.sh)" >&2; exit 2; }
ld_path=$libdir
# The NVIDIA driver of a container may sit in /usr/local/nvidia with its GLVND vendor file there.
for d in /usr/local/nvidia/lib64 /usr/local/nvidia/lib; do
  [ -d "$d" ] && ld_path=$ld_path:$d
done
export LD_LIBRARY_PATH=$ld_path${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
if [ "$local_mode" = 0 ] && ! ls /usr/share/glvnd/egl_vendor.d/*nvidia*.json >/dev/null 2>&1 &&
  [ -f /usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json ]; then
  export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
fi
# Libraries the bundle lacks and this machine does not have.
for p in "$bin"/*; do
  ldd "$p" 2>/dev/null | awk -v p="${p##*/}" '/not found/ {print p "\t" $1}'
done >"$out/missing_libraries.tsv" || true

# 1. The machine.
{
  echo "hostname=$(uname -n)"
  echo "kernel=$(uname -r)"
  echo "cores=$(nproc)"
  if command -v nvidia-smi >/dev/null; then
    echo "gpu_list=$(timeout 20 nvidia-smi -L 2>&1 | head -4 | tr '\n' ';')"
    echo "gpu_query=$(timeout 20 nvidia-smi --query-gpu=name,driver_version,memory.total \
      --format=csv,noheader 2>&1 | head -1)"
  fi
  echo "egl_vendor_files=$(find /usr/share/glvnd/egl_vendor.d/ -name '*.json' 2>/dev/null | tr '\n' ' ')" \
    "${__EGL_VENDOR_LIBRARY_FILENAMES:-}"
} >"$out/machine.txt"

# 2. EGL devices.
run_step egl_devices 20 "$bin/metawall_egl_devices" >"$out/egl_devices.json" \
  2>"$out/logs/egl_devices.log" || true

# 3. The render bench (auto: the first hardware EGL device, else Mesa's surfaceless llvmpipe).
METAWALL_BENCH_RENDER_TRIANGLES=$rb_tri METAWALL_BENCH_RENDER_FRAMES=$rb_frames \
  run_step render_bench 90 "$bin/metawall_render_bench" "$out/render_bench.json" \
  >"$out/logs/render_bench.log" 2>&1 || true

# 4. The end-to-end bench on paper-3x3.
wall=deploy/walls/paper-3x3.textproto
data=$work/data
launch() {  # launch NAME MODE LOD FRAMES WANT_S [metawall-launch flags...]
  local name=$1 mode=$2 lod=$3 frames=$4 want=$5 rc=0
  shift 5
  run_step "$name" "$want" "$bin/metawall-launch" --wall "$wall" --dataset "$data" \
    --out "$work/$name" --mode "$mode" --lod "$lod" --frames "$frames" --gaze orbit \
    --no-progress --no-movie --no-images --deadline-ms 120000 --ready-timeout 150 "$@" \
    >"$out/logs/$name.log" 2>&1 || rc=$?
  # Ended by the time limit, metawall-launch still writes the frames it made (SIGTERM).
  [ -f "$work/$name/stats.json" ] && cp "$work/$name/stats.json" "$out/$name.stats.json"
  [ -f "$work/$name/logs/renderd-0.log" ] && cp "$work/$name/logs/renderd-0.log" \
    "$out/logs/$name.renderd-0.log"
  return "$rc"
}
if run_step prep 180 "$bin/metawall-prep" --wall "$wall" --out "$data" --force \
  --synthetic skeleton --triangles "$tri" --quiet >"$out/logs/prep.log" 2>&1; then
  du -sm "$data" | cut -f1 >"$out/dataset_mib.txt"
  # The shorter runs sample the foveated run's stretch of the orbit evenly.
  full_stride=$((f_fov / f_full))
  exact_stride=$((f_fov / f_exact))
  launch fullres_exact fullres exact "$f_full" 60 --orbit-stride "$full_stride" || true
  launch foveated_cluster foveated cluster "$f_fov" 90 || true
  launch foveated_exact foveated exact "$f_exact" 60 --orbit-stride "$exact_stride" || true
  launch fullres_cluster fullres cluster "$f_full" 50 --orbit-stride "$full_stride" || true
fi

# 5. Several viewers: one viewer against two (the bench's script, the bundle's programs).
METAWALL_BENCH_VIEWERS_K="1 2" METAWALL_BENCH_VIEWERS_TRIANGLES=$v_tri \
  METAWALL_BENCH_VIEWERS_FRAMES=$v_frames METAWALL_BENCH_VIEWERS_OUT=$work/viewers/runs \
  METAWALL_BENCH_KEEP=1 run_step viewers 70 tests/bench/viewers.sh "$(dirname "$bin")" \
  >"$out/logs/viewers.log" 2>&1 || true
[ -f "$work/viewers/viewers-$v_tri.json" ] && cp "$work/viewers/viewers-$v_tri.json" \
  "$out/viewers.json"

# The summary: every figure with its unit, each step's status.
python3 - "$out" "$local_mode" "$quick" "$tri" "$rb_tri" "$rb_frames" "$budget" \
  "$(($(date +%s) - t_start))" <<'PY'
import json, math, os, re, statistics, sys

out, local_mode, quick = sys.argv[1], sys.argv[2] == "1", sys.argv[3] == "1"
tri, rb_tri, rb_frames, budget, elapsed = map(int, sys.argv[4:9])
figures = {}

def fig(name, value, unit, note=None):
    if value is None or not isinstance(value, (int, float)) or not math.isfinite(value):
        return
    figures[name] = {"value": round(float(value), 4), "unit": unit}
    if note:
        figures[name]["note"] = note

def load(name):
    try:
        with open(os.path.join(out, name)) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None

steps = {}
with open(os.path.join(out, "steps.tsv")) as f:
    for line in f:
        name, status, seconds, detail = line.rstrip("\n").split("\t")
        steps[name] = {"status": status, "seconds": float(seconds), "detail": detail}

machine = {}
with open(os.path.join(out, "machine.txt")) as f:
    for line in f:
        k, _, v = line.rstrip("\n").partition("=")
        machine[k] = v.strip()
if "gpu_query" in machine:
    parts = [p.strip() for p in machine["gpu_query"].split(",")]
    if len(parts) >= 2 and "failed" not in machine["gpu_query"].lower():
        machine["gpu_name"], machine["driver_version"] = parts[0], parts[1]
machine.setdefault("gpu_name", None)
machine.setdefault("driver_version", None)
missing = []
with open(os.path.join(out, "missing_libraries.tsv")) as f:
    missing = sorted({line.split("\t")[1].strip() for line in f if "\t" in line})
machine["missing_libraries"] = missing

egl = load("egl_devices.json") or {}
devices = egl.get("devices", [])
hardware = [d for d in devices if not d.get("software")]
egl_summary = {
    "devices": devices,
    "device_count": len(devices),
    "hardware_device_count": len(hardware),
    # The vendor renderd's "auto" gets: the first hardware device's, else Mesa's surfaceless one.
    "vendor": (hardware[0].get("vendor") if hardware else egl.get("surfaceless", {}).get("vendor")),
}
fig("egl.devices", len(devices), "devices")
fig("egl.hardware_devices", len(hardware), "devices")

render = load("render_bench.json")
if render:
    for lv in render.get("levels", []):
        p = f"render.level{lv['level']}."
        fig(p + "partition_triangles", lv["partition_triangles"], "triangles")
        fig(p + "culled_ms", lv["culled_ms"], "ms/frame")
        fig(p + "unculled_ms", lv["unculled_ms"], "ms/frame")
        fig(p + "culled_triangles_per_s", lv["culled_triangles_per_s"], "triangles/s")
        fig(p + "unculled_triangles_per_s", lv["unculled_triangles_per_s"], "triangles/s")
        fig(p + "cluster_ratio", lv["cluster_ratio"], "fraction of clusters drawn")
        fig(p + "cull_speedup", lv["speedup"], "x (unculled / culled frame time)")
        fig(p + "readback_ms", lv["readback_ms"], "ms/frame")
        fig(p + "encode_ms", lv["encode_ms"], "ms/frame")

if steps.get("prep", {}).get("status") == "ok":
    fig("prep.seconds", steps["prep"]["seconds"], "s", f"{tri} triangles, paper-3x3")
    try:
        fig("prep.dataset_size", float(open(os.path.join(out, "dataset_mib.txt")).read()), "MiB")
    except (OSError, ValueError):
        pass

def median(v):
    return statistics.median(v) if v else None

def pct(v, p):
    v = sorted(v)
    return v[max(0, min(len(v) - 1, math.ceil(p * len(v)) - 1))] if v else None

runs = {}
for name in ("fullres_exact", "foveated_cluster", "foveated_exact", "fullres_cluster"):
    s = load(f"{name}.stats.json")
    if not s or not s.get("frames"):
        continue
    frames = s["frames"]
    # Frames at the start include loading and the pipeline filling.
    warm = max(2, min(5, len(frames) // 4))
    steady = frames[warm:]
    ms = [f["frame_ms"] for f in steady if f.get("frame_ms") is not None]
    if not ms:
        continue
    g2p = [f["gaze_to_photon_ms"] for f in steady if f.get("gaze_to_photon_ms") is not None]
    busiest = [f["renderer_cpu_ms_max"] for f in steady if f.get("renderer_cpu_ms_max")]
    tris = [sum(r["triangles_drawn"] for r in f["renderers"]) for f in steady]
    sent = [sum(r["bytes_sent"] for r in f["renderers"]) for f in steady]
    mean = statistics.mean(ms)
    r = runs[name] = {"frames": len(frames), "steady_frames": len(ms),
                      "median": median(ms), "truncated": steps.get(name, {}).get("status") != "ok"}
    p = f"e2e.{name}."
    fig(p + "frames", len(frames), "frames")
    fig(p + "frame_ms_median", median(ms), "ms")
    fig(p + "frame_ms_p99", pct(ms, 0.99), "ms")
    fig(p + "frame_time_cv", 100 * statistics.pstdev(ms) / mean if len(ms) > 1 else None, "%",
        f"over {len(ms)} frames after the first {warm}")
    fig(p + "fps", 1000 / median(ms), "frames/s")
    fig(p + "gaze_to_photon_p50", pct(g2p, 0.5), "ms")
    fig(p + "gaze_to_photon_p99", pct(g2p, 0.99), "ms")
    fig(p + "busiest_renderer_cpu_ms_median", median(busiest), "ms")
    fig(p + "triangles_drawn_median", median(tris), "triangles/frame")
    fig(p + "bytes_per_frame_median", median(sent), "bytes/frame")
    fig(p + "frames_degraded", s.get("summary", {}).get("frames_degraded", 0), "frames")

def ratio(name, num, den, unit):
    if num in runs and den in runs and runs[den]["median"]:
        fig(name, runs[num]["median"] / runs[den]["median"], unit)

# Foveated against fullres (the paper's baseline: fullres, exact LOD).
ratio("e2e.speedup.foveated_exact_vs_fullres_exact", "fullres_exact", "foveated_exact", "x")
ratio("e2e.speedup.foveated_cluster_vs_fullres_exact", "fullres_exact", "foveated_cluster", "x")
ratio("e2e.speedup.foveated_cluster_vs_fullres_cluster", "fullres_cluster", "foveated_cluster", "x")
ratio("e2e.speedup.cluster_vs_exact_foveated", "foveated_exact", "foveated_cluster", "x")

# Several viewers: one viewer and two, and two over one.
viewers = load("viewers.json") or {}
for k in ("1", "2"):
    if k in viewers:
        fig(f"viewers.k{k}.frame_ms_median", viewers[k]["frame_ms"], "ms")
        fig(f"viewers.k{k}.busiest_cpu_ms_median", viewers[k]["busiest_cpu_ms"], "ms",
            "the busiest renderer's CPU time per frame")
if "1" in viewers and "2" in viewers:
    for key, name, note in (("frame_ms", "frame_time", "goal: at most 1.6"),
                            ("busiest_cpu_ms", "busiest_cpu", None)):
        if viewers["1"][key]:
            fig(f"viewers.two_over_one.{name}", viewers["2"][key] / viewers["1"][key], "x", note)

renderd_gl = None
for name in ("foveated_cluster", "fullres_exact", "foveated_exact", "fullres_cluster"):
    try:
        m = re.search(r"GL context: (.*)|on (.*via EGL.*)", open(
            os.path.join(out, "logs", f"{name}.renderd-0.log")).read())
    except OSError:
        continue
    if m:
        renderd_gl = (m.group(1) or m.group(2)).strip()
        break

gl = render.get("gl") if render else None
result = {
    "schema": "metawall-gpu-check/1",
    "mode": "local" if local_mode else "gpu",
    "quick": quick,
    "sizes": {"dataset_triangles": tri, "render_bench_triangles": rb_tri,
              "render_bench_frames": rb_frames, "wall": "paper-3x3"},
    "budget_s": budget,
    "elapsed_s": elapsed,
    "machine": machine,
    "egl": egl_summary,
    "gl": gl,
    "renderd_gl_context": renderd_gl,
    # Whether the render bench ran on a GPU rather than Mesa's software rasteriser.
    "on_gpu": bool(gl) and not re.search(r"llvmpipe|softpipe|swrast", gl),
    "steps": steps,
    "runs": runs,
    "figures": figures,
}
result["ok"] = all(s["status"] == "ok" for s in steps.values()) and bool(figures)
with open(os.path.join(out, "gpu-check.json"), "w") as f:
    json.dump(result, f, indent=1)
    f.write("\n")
print(f"check.sh: {'local (Mesa)' if local_mode else 'gpu'}{' quick' if quick else ''} run, "
      f"{elapsed} s; GPU {machine['gpu_name']}, driver {machine['driver_version']}; EGL vendor "
      f"{egl_summary['vendor']}; GL {gl}")
for name, s in steps.items():
    print(f"  {name:>17}: {s['status']} ({s['seconds']:.1f} s)")
for name, v in figures.items():
    print(f"  {name} = {v['value']:g} {v['unit']}")
if missing:
    print(f"  missing libraries: {' '.join(missing)}")
print(f"check.sh: {os.path.join(out, 'gpu-check.json')}")
sys.exit(0 if result["ok"] else 1)
PY
