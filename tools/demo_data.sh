#!/usr/bin/env bash
# The demo's data set, made once: a 300k-triangle synthetic skeleton for the demo-3x3 wall in
# data/demo-skeleton (make demo and make live). A data set from an older build (a manifest or a
# partition format this checkout does not read) is rebuilt.
#   tools/demo_data.sh BUILD_DIR LOG_FILE
set -euo pipefail
build=$1
log=$2
data=data/demo-skeleton
# The formats this checkout reads, and the first partition's (its header's u32 at byte 8).
manifest_version=$(grep -o 'kManifestVersion = [0-9]*' libs/dataset/include/metawall/dataset/dataset.h |
  grep -o '[0-9]*$')
partition_version=$(grep -o 'kPartitionFormatVersion = [0-9]*' \
  libs/mesh/include/metawall/mesh/partition_file.h | grep -o '[0-9]*$')
first=$(find "$data/foveated" -name '*.mwpart' 2>/dev/null | sort | head -1 || true)
have=""
[ -n "$first" ] && have=$(od -An -t u4 -j 8 -N 4 "$first" | tr -d ' ')
if [ -f "$data/manifest.textproto" ] &&
  grep -q "^version: $manifest_version\$" "$data/manifest.textproto" &&
  [ "$have" = "$partition_version" ]; then
  echo "data set $data exists (delete it to rebuild)"
else
  "$build/bin/metawall-prep" --wall deploy/walls/demo-3x3.textproto --out "$data" --force \
    --synthetic skeleton --triangles 300000 2>&1 | tee "$log"
fi
