#!/usr/bin/env bash
# The GPU check kit's bundle (tests/gpu/README.md): the programs tests/gpu/check.sh runs, stripped,
# and the shared libraries they load that a bare GPU machine may lack, under one folder (ignored
# by git) that a device call carries along with the working tree.
#   tests/gpu/bundle.sh [BUILD_DIR] [OUT_DIR]   (default build, tests/gpu/bundle)
# Layout: OUT_DIR/bundle.tar.xz holding bin/ (metawall-* and the benches) and lib/ (the
# libraries), which check.sh unpacks on the GPU machine, and OUT_DIR/MANIFEST. With
# METAWALL_GPU_BUNDLE_PACK=dir, bin/ and lib/ stay unpacked and the size is not limited (the kit's
# ctest: nothing is carried, and xz -9e takes minutes on two cores).
# Left out: glibc, libstdc++ / libgcc_s, and the libraries of a Debian-like base system whose
# sonames Debian 12 and Ubuntu 24.04 share (zlib, xz, zstd, systemd, OpenSSL, GnuTLS, ...: the
# FFmpeg and SDL2 that compositord and launch link pull in 180 MiB, over the limit even packed);
# check.sh lists any library the GPU machine then lacks. Also left out: every vendor GL driver
# (Mesa's libEGL_mesa, its DRI drivers; the GPU machine has NVIDIA's). Kept: GLVND's
# vendor-neutral libEGL.so.1, libOpenGL.so.0 and libGLdispatch.so.0, which load the vendor's
# driver through /usr/share/glvnd/egl_vendor.d. The data set is not bundled: check.sh makes it on
# the GPU machine with the bundled metawall-prep (a paper-3x3 data set of the Visible Human's
# size is hundreds of MiB; making it takes well under a minute there).
# Fails when a program is missing or the bundle is over 48 MiB (a device call carries 64 MiB).
set -euo pipefail
build=${1:-build}
out=${2:-tests/gpu/bundle}
limit_mib=48
programs=(metawall-prep metawall-stated metawall-renderd metawall-compositord metawall-launch
  metawall-handheld metawall_render_bench metawall_egl_devices)

for p in "${programs[@]}"; do
  if [ ! -x "$build/bin/$p" ]; then
    echo "bundle.sh: $build/bin/$p is missing (cmake --build $build --target metawall_gpu_kit" \
      "${programs[*]:0:6})" >&2
    exit 1
  fi
done
pack=${METAWALL_GPU_BUNDLE_PACK:-xz}
rm -rf "$out"
stage=$out
[ "$pack" = dir ] || stage=$out/stage
mkdir -p "$stage/bin" "$stage/lib"

# A library stays out when every Debian-like machine has it under the same soname.
system_lib() {
  case $1 in
    linux-vdso.so.* | ld-linux*.so.* | libc.so.* | libm.so.* | libpthread.so.* | libdl.so.* | \
      librt.so.* | libresolv.so.* | libutil.so.* | libstdc++.so.* | libgcc_s.so.*) return 0 ;;
    libz.so.1 | liblzma.so.5 | libzstd.so.1 | libbz2.so.1.0 | liblz4.so.1 | libcap.so.2 | \
      libgcrypt.so.20 | libgpg-error.so.0 | libselinux.so.1 | libpcre2-8.so.0 | libmount.so.1 | \
      libblkid.so.1 | libsystemd.so.0 | libudev.so.1 | libcrypto.so.3 | libssl.so.3 | \
      libgnutls.so.30 | libnettle.so.8 | libhogweed.so.6 | libgmp.so.10 | libp11-kit.so.0 | \
      libtasn1.so.6 | libidn2.so.0 | libffi.so.8 | libexpat.so.1 | libmd.so.0) return 0 ;;
  esac
  return 1
}

declare -A libs=()
for p in "${programs[@]}"; do
  cp "$build/bin/$p" "$stage/bin/$p"
  strip --strip-unneeded "$stage/bin/$p"
  while read -r name arrow path _; do
    [ "$arrow" = "=>" ] || continue
    if [ "$path" = "not" ]; then
      echo "bundle.sh: $p needs $name, which is not found here" >&2
      exit 1
    fi
    system_lib "$name" || libs[$name]=$path
  done < <(ldd "$build/bin/$p")
done
for name in "${!libs[@]}"; do
  case $name in
    *mesa* | *_dri* | libgallium* | libLLVM*)
      echo "bundle.sh: $name is a vendor GL driver; it does not belong in the bundle" >&2
      exit 1
      ;;
  esac
  cp -L "${libs[$name]}" "$stage/lib/$name"
  chmod u+w "$stage/lib/$name"
  strip --strip-unneeded "$stage/lib/$name"
done

{
  echo "# made by tests/gpu/bundle.sh from $build on $(uname -n), $(date -u +%FT%TZ)"
  echo "git $(git rev-parse --short HEAD 2>/dev/null || echo unknown)$(git diff --quiet 2>/dev/null || echo ' (modified tree)')"
  (cd "$stage" && find bin lib -type f -printf '%s %p\n' | sort -k2)
} >"$out/MANIFEST.tmp"
mv "$out/MANIFEST.tmp" "$out/MANIFEST"
if [ "$pack" != dir ]; then
  echo "bundle.sh: packing $(du -sm "$stage" | cut -f1) MiB with xz -9e (a few minutes)"
  tar -C "$stage" -cf - bin lib | xz -9e -T1 >"$out/bundle.tar.xz"
  rm -rf "$stage"
fi

bytes=$(du -sb "$out" | cut -f1)
mib=$(((bytes + 1048575) / 1048576))
if [ "$pack" != dir ] && [ "$mib" -gt "$limit_mib" ]; then
  echo "bundle.sh: $out is $mib MiB, over the $limit_mib MiB limit" >&2
  exit 1
fi
echo "bundle.sh: $out: ${#programs[@]} programs, ${#libs[@]} libraries, $mib MiB (limit $limit_mib MiB)"
