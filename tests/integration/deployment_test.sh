#!/usr/bin/env bash
# The README's "Running on a wall", step by step, for every node of deploy/walls/lab-3x3.textproto:
# the plan, one data set per render node, each node's units with the one stream key of the wall,
# the install commands `units` prints run into a directory per node instead of /, and
# `units --check` on each of them. A node missing its data set, or given another node's, fails
# the check by name.
#   deployment_test.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
bin=$(cd "$1" && pwd)/bin
wall=$(cd "$2" && pwd)/deploy/walls/lab-3x3.textproto
work=$(mktemp -d /tmp/metawall-deploy-XXXXXX)
trap 'rm -rf "$work"' EXIT
cd "$work"
fail() { echo "deployment: $*" >&2; exit 1; }

"$bin/metawall-prep" plan --wall "$wall" --triangles 9124090 | grep -q "^  node 10.0.0.35: renderers 8, 9" ||
  fail "the plan has no line for node 10.0.0.35"

render_nodes="10.0.0.31 10.0.0.32 10.0.0.33 10.0.0.34 10.0.0.35"
for node in $render_nodes; do
  "$bin/metawall-prep" --wall "$wall" --synthetic skeleton --triangles 20000 --node "$node" \
    --out "ds-$node" --quiet
done

"$bin/metawall-launch" units --wall "$wall" --node 10.0.0.10 --out units/10.0.0.10 \
  --bin-dir /usr/bin >/dev/null
for node in 10.0.0.21 10.0.0.22 10.0.0.23 $render_nodes; do
  mkdir -p "units/$node/metawall" && cp units/10.0.0.10/metawall/stream.key "units/$node/metawall/"
  "$bin/metawall-launch" units --wall "$wall" --node "$node" --out "units/$node" --bin-dir /usr/bin \
    --gpu mesa > "units-$node.log"
  grep -q "^stream key: kept" "units-$node.log" || fail "units for $node did not keep the wall's key"
done

# What the printed install commands do, under root/NODE; the programs and a render node's GPU
# device come from this machine (/dev/null stands for /dev/dri/renderD128: a character device).
for node in 10.0.0.10 10.0.0.21 10.0.0.22 10.0.0.23 $render_nodes; do
  root=root/$node
  mkdir -p "$root/etc/systemd/system" "$root/etc/metawall" "$root/usr/bin" "$root/dev/dri"
  cp -r "units/$node/systemd/." "$root/etc/systemd/system/"
  cp "units/$node/metawall/wall.textproto" "units/$node"/metawall/*.env "$root/etc/metawall/"
  install -m 0600 "units/$node/metawall/stream.key" "$root/etc/metawall/"
  for d in udev sysusers.d; do
    [ -d "units/$node/$d" ] || continue
    target=$([ $d = udev ] && echo etc/udev/rules.d || echo etc/sysusers.d)
    mkdir -p "$root/$target" && cp "units/$node/$d/." -r "$root/$target/"
  done
  for p in stated renderd compositord; do ln -s "$bin/metawall-$p" "$root/usr/bin/metawall-$p"; done
  ln -s /dev/null "$root/dev/dri/renderD128"
  case " $render_nodes " in
    *" $node "*) mkdir -p "$root/srv/metawall" && cp -r "ds-$node" "$root/srv/metawall/dataset" ;;
  esac
done

for node in 10.0.0.10 10.0.0.21 10.0.0.22 10.0.0.23 $render_nodes; do
  "$bin/metawall-launch" units --wall "$wall" --node "$node" --check --root "root/$node" \
    --bin-dir /usr/bin --gpu mesa --out "units/$node" > "check-$node.log" ||
    { cat "check-$node.log" >&2; fail "node $node does not check"; }
  grep -q "^node $node of wall 'lab-3x3': all [0-9]* ok" "check-$node.log" ||
    fail "no summary for $node: $(tail -1 "check-$node.log")"
done

# Another node's data set: the check says whose it is.
rm -rf root/10.0.0.31/srv/metawall/dataset && cp -r ds-10.0.0.32 root/10.0.0.31/srv/metawall/dataset
if "$bin/metawall-launch" units --wall "$wall" --node 10.0.0.31 --check --root root/10.0.0.31 \
    --bin-dir /usr/bin --gpu mesa > check-wrong.log; then
  fail "node 10.0.0.31 checks with node 10.0.0.32's data set"
fi
grep -q "written for node 10.0.0.32" check-wrong.log || { cat check-wrong.log >&2; fail "no node named"; }
echo "deployment: ok"
