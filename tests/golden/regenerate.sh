#!/usr/bin/env bash
# Regenerates the golden images of tests/unit/render/golden_test.cpp (tests/golden/*.png) with
# this machine's renderer (llvmpipe in CI): builds the render tests, runs the Golden tests with
# METAWALL_REGENERATE_GOLDEN=1 (which writes the PNGs instead of comparing), then runs them again
# to check. Look at the images before committing them.
#   tests/golden/regenerate.sh [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/../.."
build=${1:-build}
cmake --build "$build" -j2 --target metawall_render_tests
METAWALL_REGENERATE_GOLDEN=1 "$build/bin/metawall_render_tests" --gtest_filter='Golden.*'
"$build/bin/metawall_render_tests" --gtest_filter='Golden.*'
ls -l tests/golden/*.png
