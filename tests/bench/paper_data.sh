# Sourced by the end-to-end benches: the paper-3x3 data set of a synthetic skeleton of the Visible
# Human's size, made once in out/bench/launch/data and kept while the wall file and the triangle
# count stay the same (a stamp beside it says which it was made for).
#   paper_data BIN_DIR WALL TRIANGLES   prints the data set's folder, making it first if needed
paper_data() {
  local bin=$1 wall=$2 tri=$3 data=out/bench/launch/data t0
  local stamp="$data/.bench-stamp"
  local want
  want="$tri $(sha256sum "$wall" | cut -c1-16)"
  if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    t0=$(date +%s)
    mkdir -p "$(dirname "$data")"
    "$bin/metawall-prep" --wall "$wall" --out "$data" --force --synthetic skeleton \
      --triangles "$tri" --quiet >&2
    echo "$want" >"$stamp"
    echo "data set: $(du -sh "$data" | cut -f1) in $(($(date +%s) - t0)) s (metawall-prep)" >&2
  fi
  echo "$data"
}
