#!/usr/bin/env bash
# The demo's data set, made once: a 300k-triangle synthetic skeleton for the demo-3x3 wall in
# data/demo-skeleton (make demo and make live). A data set from an older build (manifest version
# 1: no cluster LOD hierarchy) is rebuilt.
#   tools/demo_data.sh BUILD_DIR LOG_FILE
set -euo pipefail
build=$1
log=$2
data=data/demo-skeleton
if [ -f "$data/manifest.textproto" ] && grep -q '^version: 2$' "$data/manifest.textproto"; then
  echo "data set $data exists (delete it to rebuild)"
else
  "$build/bin/metawall-prep" --wall deploy/walls/demo-3x3.textproto --out "$data" --force \
    --synthetic skeleton --triangles 300000 2>&1 | tee "$log"
fi
