#!/usr/bin/env bash
# The GPU check kit's ctest (gpu_kit.CheckLocalQuick): bundles the build's programs unpacked
# (tests/gpu/bundle.sh with METAWALL_GPU_BUNDLE_PACK=dir), runs tests/gpu/check.sh --local in quick
# mode (METAWALL_GPU_CHECK_QUICK=1: a 60k-triangle data set, a few frames per run) on this
# machine's Mesa, and checks that gpu-check.json holds every step as ok and every expected figure
# as a finite number with a unit.
#   tests/gpu/test_check_local.sh BUILD_DIR   (run from the source root)
set -euo pipefail
build=${1:?usage: test_check_local.sh BUILD_DIR}
dir=$build/tests/gpu/check-local
rm -rf "$dir"
mkdir -p "$dir"
METAWALL_GPU_BUNDLE_PACK=dir tests/gpu/bundle.sh "$build" "$dir/bundle"
rc=0
METAWALL_GPU_CHECK_QUICK=${METAWALL_GPU_CHECK_QUICK:-1} \
  tests/gpu/check.sh --local --bundle "$dir/bundle" --out "$dir/out" || rc=$?
python3 - "$dir/out/gpu-check.json" "$rc" <<'PY'
import json, math, sys

r = json.load(open(sys.argv[1]))
errors = []
for key in ("schema", "mode", "machine", "egl", "gl", "renderd_gl_context", "steps", "figures",
            "elapsed_s", "ok"):
    if key not in r:
        errors.append(f"no key {key}")
if r.get("mode") != "local":
    errors.append(f"mode {r.get('mode')!r}, not 'local'")
for key in ("gpu_name", "driver_version", "cores", "kernel", "missing_libraries"):
    if key not in r.get("machine", {}):
        errors.append(f"no machine.{key}")
if r.get("machine", {}).get("missing_libraries"):
    errors.append(f"missing libraries: {r['machine']['missing_libraries']}")
if not r.get("egl", {}).get("vendor"):
    errors.append("no EGL vendor")
want_steps = ["egl_devices", "render_bench", "prep", "fullres_exact", "foveated_cluster",
              "foveated_exact", "fullres_cluster", "viewers"]
for s in want_steps:
    st = r.get("steps", {}).get(s, {}).get("status")
    if st != "ok":
        errors.append(f"step {s}: {st}")
want = ["egl.devices", "prep.seconds", "prep.dataset_size"]
for lv in range(3):
    want += [f"render.level{lv}.{k}" for k in ("culled_ms", "unculled_ms",
             "culled_triangles_per_s", "cluster_ratio", "readback_ms", "encode_ms")]
for run in want_steps[3:7]:
    want += [f"e2e.{run}.{k}" for k in ("frames", "frame_ms_median", "frame_ms_p99",
             "frame_time_cv", "gaze_to_photon_p50", "gaze_to_photon_p99",
             "bytes_per_frame_median")]
want += ["e2e.speedup.foveated_exact_vs_fullres_exact",
         "e2e.speedup.foveated_cluster_vs_fullres_exact",
         "e2e.speedup.foveated_cluster_vs_fullres_cluster"]
want += [f"viewers.k{k}.{n}" for k in (1, 2) for n in ("frame_ms_median", "busiest_cpu_ms_median")]
want += ["viewers.two_over_one.frame_time", "viewers.two_over_one.busiest_cpu"]
figs = r.get("figures", {})
for name in want:
    f = figs.get(name)
    if not isinstance(f, dict) or not f.get("unit"):
        errors.append(f"figure {name} missing or without a unit")
    elif not isinstance(f.get("value"), (int, float)) or not math.isfinite(f["value"]):
        errors.append(f"figure {name} = {f.get('value')!r} is not a finite number")
for name in [n for n in want if n.endswith("_ms_median") or n.endswith("_per_s")]:
    if name in figs and not figs[name]["value"] > 0:
        errors.append(f"figure {name} = {figs[name]['value']} is not positive")
if sys.argv[2] != "0":
    errors.append(f"check.sh exited {sys.argv[2]}")
if r.get("ok") is not True:
    errors.append("ok is not true")
if errors:
    print("gpu-check.json: " + "; ".join(errors))
    sys.exit(1)
print(f"gpu-check.json: {len(figs)} figures, every expected one finite; {r['elapsed_s']} s")
PY
