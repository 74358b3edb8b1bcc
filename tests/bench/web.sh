#!/usr/bin/env bash
# The web handheld's figures, in Debian's chromium (tests/browser/web_handheld_test.py):
#   - page-to-snapshot latency over 1,000 touch moves on the miniature, one per 60 Hz frame: the
#     time from the page sending a gaze to the page seeing stated report it, p50 and p95;
#   - 8 phones at once, 8 pages side by side, each dragged in turn 99 times: updates lost.
#   tests/bench/web.sh [BUILD_DIR]
set -euo pipefail
build=${1:-build}
out=out/bench
mkdir -p "$out"
test=tests/browser/web_handheld_test.py
/usr/bin/python3 "$test" --bin-dir "$build/bin" --source-dir . --artifacts "$out/web" \
  --json "$out/web_latency.json" --moves 1000 latency
/usr/bin/python3 "$test" --bin-dir "$build/bin" --source-dir . --artifacts "$out/web" \
  --json "$out/web_phones.json" --moves 100 phones
/usr/bin/python3 - "$out/web_latency.json" "$out/web_phones.json" <<'PY'
import json, sys
lat, phones = (json.load(open(p)) for p in sys.argv[1:])
print(f"web handheld: page-to-snapshot p50 {lat['p50_ms']:.1f} ms, p95 {lat['p95_ms']:.1f} ms, "
      f"max {lat['max_ms']:.1f} ms over {lat['measured']} of {lat['moves']} touch moves "
      f"({lat['sent']} gaze messages sent); goal of the drag test: within 100 ms")
s = phones["stated"]
print(f"web handheld: {phones['phones']} phones at once, {min(phones['sent_per_phone'])}-"
      f"{max(phones['sent_per_phone'])} updates sent each: stated received "
      f"{s['packets_received']}, accepted {s['packets_accepted']}, dropped {s['dropped'] or 0}")
PY
