#!/usr/bin/env bash
# metawall-bridge@.service as the package installs it (metawall_packaged_units, the units
# generator's packaged defaults, for the prefix /usr) passes `systemd-analyze verify --root=` with
# the program in place, warns about nothing of ours, keeps no template placeholder, loads no
# stream key (a bridge opens no stream), and fails verify once the program is missing.
#   unit_verify_test.sh PACKAGED_UNITS BRIDGE_BINARY
set -euo pipefail
packaged=$1
binary=$2
scratch=$(mktemp -d /tmp/metawall-bridge-unit-XXXXXX)
trap 'rm -rf "$scratch"' EXIT
fail() { echo "bridge unit: $*" >&2; exit 1; }
command -v systemd-analyze >/dev/null || fail "systemd-analyze is missing (deploy/install-deps.sh installs it)"

root="$scratch/root"
unit="$root/usr/lib/systemd/system/metawall-bridge@.service"
mkdir -p "$root/usr/bin" "$(dirname "$unit")" "$root/lib/systemd" "$root/etc/metawall"
"$packaged" /usr "$root/usr" >/dev/null
! grep -En '@[A-Z_]+@' "$unit" || fail "the unit keeps a template placeholder"
grep -q '^ExecStart=/usr/bin/metawall-bridge ' "$unit" || fail "ExecStart= does not run /usr/bin/metawall-bridge"
grep -qx 'Type=notify' "$unit" || fail "the unit is not Type=notify"
grep -q '^Documentation=man:metawall-bridge(1)' "$unit" || fail "the unit does not name its man page"
! grep -q '^LoadCredential=stream-key' "$unit" || fail "the unit hands a bridge the wall's stream key"
cp "$binary" "$root/usr/bin/metawall-bridge"
printf 'METAWALL_WALL=/etc/metawall/wall.textproto\nMETAWALL_DEVICE=7\nMETAWALL_ARGS=pupil --remote 127.0.0.1:50020 --surface wall\n' \
  >"$root/etc/metawall/bridge-pupil.env"
# The host's own units (network-online.target, ...) beside ours, as the package test does.
cp -a /lib/systemd/system "$root/lib/systemd/system"
verify() { (cd "$scratch" && systemd-analyze verify --root="$root" --man=no "$@" 2>&1); }
out=$(verify metawall-bridge@pupil.service) || fail "systemd-analyze verify failed: $out"
[ -z "$(grep metawall <<<"$out" || true)" ] || fail "systemd-analyze verify warns: $out"
rm "$root/usr/bin/metawall-bridge"
if out=$(verify metawall-bridge@pupil.service); then
  fail "verify passed without the program: $out"
fi
grep -q '/usr/bin/metawall-bridge' <<<"$out" || fail "verify did not name the missing program: $out"
echo "bridge unit: ok"
