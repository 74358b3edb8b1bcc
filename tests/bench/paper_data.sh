# Sourced by the benches: their synthetic data sets, each made once and kept while the wall file,
# the model, the triangle count and the data formats stay the same (a stamp beside the folder says
# which it was made for; inside the folder it would make prep refuse to replace it).
#   bench_data BIN_DIR WALL TRIANGLES FOLDER [MODEL]   makes FOLDER if needed (MODEL: skeleton)
#   paper_data BIN_DIR WALL TRIANGLES   the paper-3x3 skeleton of the Visible Human's size, in
#                                       out/bench/launch/data; prints the folder
bench_data() {
  local bin=$1 wall=$2 tri=$3 data=$4 model=${5:-skeleton} t0 want
  want="$model $tri $(sha256sum "$wall" | cut -c1-16) $(dataset_formats)"
  if [ ! -f "$data/manifest.textproto" ] || [ ! -f "$data.stamp" ] ||
    [ "$(cat "$data.stamp")" != "$want" ]; then
    t0=$(date +%s)
    mkdir -p "$(dirname "$data")"
    rm -f "$data/.bench-stamp"  # where the stamp was kept before
    "$bin/metawall-prep" --wall "$wall" --out "$data" --force --synthetic "$model" \
      --triangles "$tri" --quiet >&2
    echo "$want" >"$data.stamp"
    echo "data set: $(du -sh "$data" | cut -f1) in $(($(date +%s) - t0)) s (metawall-prep)" >&2
  fi
}

paper_data() {
  bench_data "$1" "$2" "$3" out/bench/launch/data
  echo out/bench/launch/data
}

# The versions of the partition and manifest formats this checkout reads: a data set made by an
# older build is made again rather than refused by the renderers.
dataset_formats() {
  grep -ho 'k\(PartitionFormat\|Manifest\)Version = [0-9]*' \
    libs/mesh/include/metawall/mesh/partition_file.h libs/dataset/include/metawall/dataset/dataset.h |
    tr -dc '0-9 '
}
