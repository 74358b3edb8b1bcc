#!/usr/bin/env bash
# The Debian package (cmake/Packaging.cmake) as a node installs it: cpack builds it from the build
# tree into a scratch directory (not BUILD_DIR/package, so that it never races `make package`);
# its contents list has every program, unit, rule, sysusers entry, man page, wall and the Debian
# documents; lintian reports no error or warning that the package does not override (and no
# override goes unused); the units as unpacked pass `systemd-analyze verify --root=` (systemd 252
# looks up units and ExecStart= programs inside the root) and fail it when a program is missing;
# the sysusers entry parses; every man page renders without a warning, as lintian renders it; and
# every long option each program's --help prints (its subcommands' too) is in its man page.
#   package_test.sh BUILD_DIR
set -euo pipefail
build=$(cd "$1" && pwd)
scratch=$(mktemp -d /tmp/metawall-package-XXXXXX)
trap 'rm -rf "$scratch"' EXIT
fail() { echo "package: $*" >&2; exit 1; }
for tool in cpack dpkg-deb dpkg-shlibdeps lintian systemd-analyze systemd-sysusers man col; do
  command -v "$tool" >/dev/null || fail "$tool is missing (deploy/install-deps.sh installs it)"
done

# 1. The package, from what the build tree has built.
cpack --config "$build/CPackConfig.cmake" -B "$scratch/cpack" >"$scratch/cpack.log" 2>&1 || {
  cat "$scratch/cpack.log" >&2; fail "cpack failed"; }
debs=("$scratch"/cpack/*.deb)
[ ${#debs[@]} -eq 1 ] && [ -f "${debs[0]}" ] || fail "cpack made no single .deb: ${debs[*]}"
deb=${debs[0]}
version=$(sed -n 's/^set(CPACK_PACKAGE_VERSION "\(.*\)")$/\1/p' "$build/CPackConfig.cmake")
[ -n "$version" ] || fail "no CPACK_PACKAGE_VERSION in $build/CPackConfig.cmake"
arch=$(dpkg --print-architecture)
[ "$(basename "$deb")" = "metawall_${version}-1_${arch}.deb" ] ||
  fail "$(basename "$deb") is not metawall_${version}-1_${arch}.deb"
[ "$(dpkg-deb -f "$deb" Package)" = metawall ] || fail "the package is not named metawall"
[ "$(dpkg-deb -f "$deb" Version)" = "${version}-1" ] || fail "its version is not ${version}-1"
# dpkg-shlibdeps ran: the libraries the programs link are in Depends:.
depends=$(dpkg-deb -f "$deb" Depends)
for lib in libc6 libprotobuf libstdc++6; do
  grep -q "$lib" <<<"$depends" || fail "Depends: lacks $lib: $depends"
done
control=$(dpkg-deb --ctrl-tarfile "$deb" | tar -t)
for script in postinst postrm; do
  grep -qx "./$script" <<<"$control" || fail "no $script in the package's control files"
done

# 2. Its contents.
dpkg-deb -c "$deb" | awk '{print $6}' | sed 's|^\./|/|' >"$scratch/contents"
programs=(metawall-stated metawall-renderd metawall-compositord metawall-prep metawall-launch
          metawall-ctl metawall-handheld metawall-bridge metawall-webd)
expected=(
  /usr/lib/systemd/system/metawall-stated.service
  /usr/lib/systemd/system/metawall-renderd@.service
  /usr/lib/systemd/system/metawall-compositord@.service
  /usr/lib/systemd/system/metawall.target
  /usr/lib/systemd/system/metawall-webd.service
  /usr/lib/udev/rules.d/71-metawall-usb-group.rules
  /usr/lib/sysusers.d/metawall.conf
  /usr/share/man/man8/metawall-stated.8.gz
  /usr/share/man/man8/metawall-renderd.8.gz
  /usr/share/man/man8/metawall-compositord.8.gz
  /usr/share/man/man1/metawall-prep.1.gz
  /usr/share/man/man1/metawall-launch.1.gz
  /usr/share/man/man1/metawall-ctl.1.gz
  /usr/share/man/man1/metawall-handheld.1.gz
  /usr/share/man/man1/metawall-bridge.1.gz
  /usr/share/man/man1/metawall-webd.1.gz
  /usr/share/man/man5/metawall-wall.5.gz
  /usr/share/metawall/walls/demo-3x3.textproto
  /usr/share/metawall/walls/paper-3x3.textproto
  /usr/share/metawall/walls/ccv-5x2.textproto
  /usr/share/metawall/walls/lab-3x3.textproto
  /usr/share/metawall/plot_frames.py
  /usr/share/doc/metawall/copyright
  /usr/share/doc/metawall/changelog.Debian.gz
  /usr/share/doc/metawall/systemd.md
  /usr/share/lintian/overrides/metawall
)
for p in "${programs[@]}"; do expected+=("/usr/bin/$p"); done
for f in "${expected[@]}"; do
  grep -qxF "$f" "$scratch/contents" || fail "the package lacks $f"
done
# Nothing of the build's own: no tests, no build-time helper.
if grep -E '_tests$|_replay$|metawall_packaged_units' "$scratch/contents"; then
  fail "the package holds build or test programs"
fi

# 3. lintian: every error and warning fixed or overridden with its reason; -I also shows an
# override that no longer matches anything. The overrides shown (O:) say that lintian ran its
# checks on this package and read its overrides file.
lintian -I --show-overrides "$deb" >"$scratch/lintian.log" 2>&1 || true
if grep -E '^[EW]: |unused-override|mismatched-override' "$scratch/lintian.log"; then
  fail "lintian reports the tags above (fix them, or override them in deploy/debian/lintian-overrides saying why)"
fi
grep -q '^O: metawall: ' "$scratch/lintian.log" || {
  cat "$scratch/lintian.log" >&2; fail "lintian showed none of the package's overrides"; }

# 4. The units as installed. The host's own units (sysinit.target, network-online.target, ...)
# go beside them in the root's lib/systemd/system, which systemd reads after usr/lib.
root="$scratch/root"
dpkg-deb -x "$deb" "$root"
mkdir -p "$root/lib/systemd"
cp -a /lib/systemd/system "$root/lib/systemd/system"
units=(metawall.target metawall-stated.service metawall-renderd@0.service
       metawall-compositord@0.service metawall-webd.service)
verify() { (cd "$scratch" && systemd-analyze verify --root="$root" --man=no "$@" 2>&1); }
out=$(verify "${units[@]}") || fail "systemd-analyze verify --root failed: $out"
# Warnings (an unknown directive, a bad value) do not fail verify: none may name our units.
[ -z "$(grep metawall <<<"$out" || true)" ] || fail "systemd-analyze verify warns: $out"
for u in "$root"/usr/lib/systemd/system/metawall*; do
  ! grep -En '@[A-Z_]+@' "$u" || fail "$u keeps a template placeholder"
done
for u in "$root"/usr/lib/systemd/system/*.service; do
  # A tracker's bridge opens no stream: it must not hold the wall's stream key.
  if [[ $u == */metawall-bridge@.service ]]; then
    ! grep -q '^LoadCredential=stream-key' "$u" || fail "$u hands a bridge the stream key"
  else
    grep -qx 'LoadCredential=stream-key:/etc/metawall/stream.key' "$u" ||
      fail "$u does not load the stream key"
  fi
  grep -q '^ExecStart=/usr/bin/metawall-' "$u" || fail "$u does not run /usr/bin/metawall-*"
  grep -q '^Documentation=man:metawall-' "$u" || fail "$u does not name its man page"
done
! grep -q '^Wants=' "$root/usr/lib/systemd/system/metawall.target" ||
  fail "the packaged metawall.target wants instances of no wall"
# The check looks inside the root: without its program a unit fails it.
mv "$root/usr/bin/metawall-renderd" "$scratch/metawall-renderd"
if out=$(verify metawall-renderd@0.service); then
  fail "systemd-analyze verify passed a unit whose program is missing: $out"
fi
grep -q '/usr/bin/metawall-renderd' <<<"$out" || fail "verify did not name the missing program: $out"
mv "$scratch/metawall-renderd" "$root/usr/bin/metawall-renderd"
# The sysusers entry makes the group the udev rule and stated's unit name.
out=$(systemd-sysusers --root="$root" --dry-run metawall.conf 2>&1) ||
  fail "systemd-sysusers: $out"
grep -q "Creating group 'metawall-usb'" <<<"$out" || fail "sysusers makes no metawall-usb: $out"
grep -q 'ENV{METAWALL_USB_POINTER}=="1", GROUP="metawall-usb", MODE="0660"' \
  "$root/usr/lib/udev/rules.d/71-metawall-usb-group.rules" ||
  fail "the packaged udev rule does not give marked pointers to metawall-usb"
# The maintainer scripts as dpkg runs them into another root (DPKG_ROOT): postinst makes the group
# there. Only where neither systemd nor udev runs, since their reloads would reach this machine's.
dpkg-deb -e "$deb" "$scratch/control"
if [ ! -d /run/systemd/system ] && [ ! -d /run/udev ]; then
  mkdir -p "$root/etc"  # a root dpkg installs into has one
  DPKG_ROOT="$root" sh "$scratch/control/postinst" configure >"$scratch/postinst.log" 2>&1 || {
    cat "$scratch/postinst.log" >&2; fail "postinst configure failed"; }
  grep -q '^metawall-usb:' "$root/etc/group" || fail "postinst made no group metawall-usb"
  DPKG_ROOT="$root" sh "$scratch/control/postrm" remove || fail "postrm remove failed"
else
  echo "package: systemd or udev runs here: the maintainer scripts are left to lintian's checks"
fi

# 5. Man pages: no warning from man as lintian runs it, and every option of --help in its page.
for page in "$root"/usr/share/man/man*/*.gz; do
  warnings=$(LC_ALL=C.UTF-8 MANWIDTH=80 man --warnings -E UTF-8 -l -Tutf8 -Z "$page" 2>&1 >/dev/null)
  [ -z "$warnings" ] || fail "$(basename "$page"): $warnings"
done
# Long options at the start of --help's option lines: "-h,--help", "--metrics,--http TEXT".
long_options() {
  grep -oE '^[[:space:]]+(-[A-Za-z],)?--[a-z0-9][a-z0-9-]*(,--[a-z0-9][a-z0-9-]*)*' |
    tr ',' '\n' | sed 's/^[[:space:]]*//' | grep '^--' | sort -u
}
subcommands() { sed -n '/^Subcommands:/,/^$/p' | sed -n 's/^  \([a-z][a-z-]*\)  .*/\1/p'; }
checked=0
for p in "${programs[@]}"; do
  case $p in metawall-stated | metawall-renderd | metawall-compositord) section=8 ;; *) section=1 ;; esac
  page="$root/usr/share/man/man$section/$p.$section.gz"
  text=$(LC_ALL=C.UTF-8 MANWIDTH=1000 man -l "$page" 2>/dev/null | col -b)
  help=$("$root/usr/bin/$p" --help)
  helps=("$help")
  for sub in $(subcommands <<<"$help"); do helps+=("$("$root/usr/bin/$p" "$sub" --help)"); done
  for h in "${helps[@]}"; do
    for opt in $(long_options <<<"$h"); do
      grep -qE -- "(^|[^A-Za-z0-9-])${opt}([^A-Za-z0-9-]|\$)" <<<"$text" ||
        fail "$p: $opt (in its --help) is not in $p($section); update docs/man/$p.$section"
      checked=$((checked + 1))
    done
  done
done
[ "$checked" -ge 100 ] || fail "only $checked options found in the programs' --help"
echo "package: ok ($(basename "$deb"), $checked options in the man pages)"
