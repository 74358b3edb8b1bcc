#!/usr/bin/env bash
# make live (after deploy/install-deps.sh and the build): the whole stack on this machine, live,
# until Ctrl-C: the demo-3x3 wall in one window with the overlay (gaze and viewports; 'o' toggles
# it), steered from a phone (the page's address and QR code are printed; the phone must reach this
# machine on port 8080) or by the desktop touch UI (LIVE_UI=1). Needs a display (DISPLAY).
set -euo pipefail
build=${1:-build}
out=out/live
mkdir -p "$out"
if [ -z "${DISPLAY:-}" ] && [ -z "${WAYLAND_DISPLAY:-}" ]; then
  echo "make live shows the wall in a window and needs a display: DISPLAY is not set" >&2
  echo "(headless: Xvfb :99 & DISPLAY=:99 make live; make demo writes files instead)" >&2
  exit 2
fi
./tools/demo_data.sh "$build" "$out/prep.log"
exec "$build/bin/metawall-launch" --live --overlay --wall deploy/walls/demo-3x3.textproto \
  --dataset data/demo-skeleton --out "$out" ${LIVE_UI:+--ui} ${LIVE_ARGS:-}
