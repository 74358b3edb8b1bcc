#!/usr/bin/env bash
# Installs every Debian 12 package metawall builds, tests or runs with, and only what is missing.
# Idempotent: a second run installs nothing and takes about a second. Needs root (or sudo) only
# when something is missing.
set -euo pipefail

packages=(
  # toolchain
  build-essential cmake pkg-config clang-format
  # wire, streams, wall files
  protobuf-compiler libprotobuf-dev
  # event loops and framed streams
  libevent-dev
  # rendering: EGL + OpenGL 4.5 core (Mesa llvmpipe here)
  libegl-dev libgl-dev libegl-mesa0 libgl1-mesa-dri libgbm1 libglm-dev
  # meshes: I/O and topology, simplification and clustering
  libopenmesh-dev libmeshoptimizer-dev
  # metawall-prep: glTF 2.0 meshes (.gltf, .glb), read with tinygltf (header-only; JSON by nlohmann)
  libtinygltf-dev
  # USB pointers, and umockdev to drive them in tests
  libusb-1.0-0-dev umockdev libumockdev-dev
  # sd_notify and watchdog
  libsystemd-dev
  # formatting of log lines and tables (std::format is not in g++ 12)
  libfmt-dev
  # command lines: --help, --version, validation of flags
  libcli11-dev
  # PNG tiles and frames; PNG image stacks of metawall-prep
  libpng-dev zlib1g-dev
  # metawall-prep: DICOM series (GDCM) and TIFF image stacks
  libgdcm-dev libtiff-dev
  # HMAC-SHA256 of handheld packets
  libssl-dev
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev
  # bench and test scripts
  python3
  # scan-out (libs/scanout): H.264/MP4 movies through FFmpeg's libraries; ffprobe (in ffmpeg)
  # checks the movies in tests
  libavcodec-dev libavformat-dev libavutil-dev libswscale-dev ffmpeg
  # scan-out to a window (SDL2); Xvfb and xauth give tests an X display; libx11-dev lets the
  # window test read back the X server's pixels
  libsdl2-dev xvfb xauth libx11-dev
  # scan-out to a display through KMS dumb buffers
  libdrm-dev
  # the handheld's touch UI (Dear ImGui on SDL2's renderer); xdotool drives it under Xvfb in tests
  libimgui-dev xdotool
  # deploy/systemd: systemd-analyze verify of generated units; ip netns for the multi-host test
  systemd iproute2
  # metawall-bridge: Pupil Labs Core through ZeroMQ and msgpack; the fake Pupil Capture of its
  # integration tests (tests/integration/bridge) in Debian's Python
  libzmq3-dev libmsgpack-cxx-dev python3-zmq python3-msgpack
  # metawall-webd: the web handheld's HTTP + WebSocket server; metawall-ctl pair's QR code; its
  # tests drive Debian's chromium, headless, through selenium and chromedriver, and read the live
  # window back with python3-xlib
  libwebsockets-dev libqrencode-dev chromium chromium-driver python3-selenium python3-xlib
  # metawall-launch: reading the compositors' stats lines and writing stats.json
  nlohmann-json3-dev
  # metawall-launch's frames.png and the bench's side-by-side plots (tools/launch/plot_frames.py)
  python3-matplotlib
  # make package: cpack's DEB generator runs dpkg-shlibdeps (dpkg-dev) for Depends:; its test
  # (tests/integration/package_test.sh) runs lintian on it and renders the man pages as lintian
  # does (man-db, groff-base; col from bsdextrautils)
  dpkg-dev lintian man-db groff-base bsdextrautils
)

# make fuzz: clang's libFuzzer and its sanitizer runtimes (not needed for demo or test).
if [ "${1:-}" = "--fuzz" ]; then
  packages+=(clang libclang-rt-14-dev)
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
