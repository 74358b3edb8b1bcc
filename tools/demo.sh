#!/usr/bin/env bash
# make demo: the part of the stack that runs alone today — metawall-prep builds the default data set
# for the demo wall and prints the plan. metawall-compositord exists but needs renderers; stated,
# renderd and the launcher are the next issues; until they land, this is what the demo runs.
set -euo pipefail
build=${1:-build}
bin="$build/bin"
wall=deploy/walls/demo-3x3.textproto
data=data/demo-skeleton
out=out/demo
mkdir -p "$out"

echo "== metawall demo: prep + plan (stated, renderd and the launcher are not built yet) =="
if [ -f "$data/manifest.textproto" ]; then
  echo "data set $data exists (delete it to rebuild)"
else
  "$bin/metawall-prep" --wall "$wall" --out "$data" --synthetic skeleton --triangles 300000 \
    2>&1 | tee "$out/prep.log"
fi
cp "$data/manifest.textproto" "$out/manifest.textproto"
"$bin/metawall-prep" plan --wall "$wall" --triangles 300000 | tee "$out/plan.txt"
echo
"$bin/metawall-prep" plan --wall deploy/walls/paper-3x3.textproto --triangles 9124090 \
  | tee "$out/plan-paper-3x3.txt"
echo
echo "demo output in $out/: prep.log, manifest.textproto, plan.txt, plan-paper-3x3.txt"
