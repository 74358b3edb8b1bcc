#!/usr/bin/env bash
# cmake --install into a scratch prefix: every program, the example walls, the deployment notes,
# the packaged units, udev rule and sysusers entry (rendered for that prefix), the man pages and
# the Debian documents land where a wall node expects them, and the installed programs run from
# there; the installed launcher's units load the wall's stream key it made.
#   install_test.sh BUILD_DIR
set -euo pipefail
build=$1
prefix=$(mktemp -d /tmp/metawall-install-XXXXXX)
trap 'rm -rf "$prefix"' EXIT
cmake --install "$build" --prefix "$prefix" >/dev/null
for p in metawall-stated metawall-renderd metawall-compositord metawall-prep metawall-launch \
         metawall-ctl metawall-handheld; do
  [ -x "$prefix/bin/$p" ] || { echo "install: $prefix/bin/$p is missing" >&2; exit 1; }
  "$prefix/bin/$p" --version >/dev/null || { echo "install: $p --version failed" >&2; exit 1; }
done
[ -f "$prefix/share/metawall/walls/paper-3x3.textproto" ] || { echo "install: no walls" >&2; exit 1; }
[ -f "$prefix/share/doc/metawall/systemd.md" ] || { echo "install: no systemd notes" >&2; exit 1; }
[ -f "$prefix/share/metawall/plot_frames.py" ] || { echo "install: no plot_frames.py" >&2; exit 1; }
# The packaged defaults, rendered for this prefix: units, udev rule, sysusers entry; the man pages
# and the Debian documents.
for f in lib/systemd/system/metawall-stated.service lib/systemd/system/metawall-renderd@.service \
         lib/systemd/system/metawall-compositord@.service lib/systemd/system/metawall.target \
         lib/udev/rules.d/71-metawall-usb-group.rules lib/sysusers.d/metawall.conf \
         share/man/man8/metawall-stated.8.gz share/man/man8/metawall-renderd.8.gz \
         share/man/man8/metawall-compositord.8.gz share/man/man1/metawall-prep.1.gz \
         share/man/man1/metawall-launch.1.gz share/man/man1/metawall-ctl.1.gz \
         share/man/man1/metawall-handheld.1.gz share/man/man5/metawall-wall.5.gz \
         share/doc/metawall/copyright share/doc/metawall/changelog.Debian.gz; do
  [ -f "$prefix/$f" ] || { echo "install: $prefix/$f is missing" >&2; exit 1; }
done
for u in "$prefix"/lib/systemd/system/*.service; do
  grep -q "^ExecStart=$prefix/bin/metawall-" "$u" || {
    echo "install: $u does not run the programs of $prefix/bin" >&2; exit 1; }
  grep -q "^Documentation=man:metawall-.* file:$prefix/share/doc/metawall/systemd.md\$" "$u" || {
    echo "install: $u does not name its man page and $prefix's notes" >&2; exit 1; }
done
grep -qx 'g metawall-usb -' "$prefix/lib/sysusers.d/metawall.conf" || {
  echo "install: the sysusers entry does not make metawall-usb" >&2; exit 1; }
gzip -t "$prefix/share/man/man1/metawall-launch.1.gz" || { echo "install: bad man page" >&2; exit 1; }
# The installed launcher writes units that run the programs beside it and name the notes
# installed with it, wherever the prefix is.
"$prefix/bin/metawall-launch" units --wall "$prefix/share/metawall/walls/paper-3x3.textproto" \
  --node 127.0.0.1 --out "$prefix/units" >/dev/null
grep -q "ExecStart=$prefix/bin/metawall-" "$prefix"/units/systemd/*.service || {
  echo "install: the units do not run $prefix/bin" >&2; exit 1; }
grep -q "Documentation=man:metawall-.* file:$prefix/share/doc/metawall/systemd.md" \
  "$prefix"/units/systemd/*.service || {
  echo "install: the units' Documentation= is not $prefix/share/doc/metawall/systemd.md" >&2; exit 1; }
# One stream key for the wall, owner-only, that every daemon unit hands its daemon as a credential.
key="$prefix/units/metawall/stream.key"
[ "$(stat -c %a "$key" 2>/dev/null)" = 600 ] || { echo "install: no 0600 $key" >&2; exit 1; }
grep -Eqx '[0-9a-f]{64}' "$key" || { echo "install: $key is not 64 hex digits" >&2; exit 1; }
for u in "$prefix"/units/systemd/*.service; do
  grep -qx "LoadCredential=stream-key:/etc/metawall/stream.key" "$u" || {
    echo "install: $u does not load the stream key" >&2; exit 1; }
done
echo "install: ok"
