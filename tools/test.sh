#!/usr/bin/env bash
# Sets up (apt packages), builds and runs the whole test suite, including the format check and
# the sanitizer jobs (ASan+UBSan over the whole suite, TSan over paging; SANITIZERS=0 skips
# them). The main ctest run comes last, so its summary closes the output.
# Usage: tools/test.sh            (build dir: build/, override with BUILD_DIR=...)
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
BUILD_DIR=${BUILD_DIR:-build}
JOBS=${JOBS:-$(nproc)}
bash tools/check_format.sh
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DBRICKRAY_BUILD_TESTS=ON
cmake --build "$BUILD_DIR" -j "$JOBS"

if [ "${SANITIZERS:-1}" != "0" ]; then
  cmake -S . -B "$BUILD_DIR-asan" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBRICKRAY_SANITIZE=address
  cmake --build "$BUILD_DIR-asan" -j "$JOBS"
  ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
    LSAN_OPTIONS=suppressions="$PWD/tests/lsan_lavapipe.supp":print_suppressions=0 \
    ctest --test-dir "$BUILD_DIR-asan" --output-on-failure -j "$JOBS"
  cmake -S . -B "$BUILD_DIR-tsan" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBRICKRAY_SANITIZE=thread
  cmake --build "$BUILD_DIR-tsan" -j "$JOBS" --target paging_tests
  TSAN_OPTIONS=halt_on_error=1 "$BUILD_DIR-tsan/paging/paging_tests"
fi

ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS"
