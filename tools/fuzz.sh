#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan+UBSan) and runs each for SECONDS (default 60).
# Crashing inputs land in build-fuzz/crashes/; copy them to tests/fuzz/regressions/<target>-NAME
# once fixed, so the regression test replays them in every build.
# Usage: tools/fuzz.sh [SECONDS] [TARGET...]   (targets: store nifti nrrd raw zarray brick)
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_EACH=${1:-60}
shift || true
TARGETS=${*:-store nifti nrrd raw zarray brick}
CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DBRICKRAY_BUILD_FUZZERS=ON > /dev/null
mkdir -p build-fuzz/crashes
for t in $TARGETS; do
  cmake --build build-fuzz --target "fuzz_$t" > /dev/null
  mkdir -p "build-fuzz/corpus/$t"
  cp tests/fuzz/regressions/"$t"-* "build-fuzz/corpus/$t/" 2>/dev/null || true
  echo "fuzz_$t: ${SECONDS_EACH}s" >&2
  ASAN_OPTIONS=detect_leaks=1 LSAN_OPTIONS=suppressions=tests/fuzz/lsan.supp \
    "build-fuzz/tests/fuzz/fuzz_$t" "build-fuzz/corpus/$t" \
    -max_total_time="$SECONDS_EACH" -max_len=16384 -timeout=10 -rss_limit_mb=2048 \
    -artifact_prefix="build-fuzz/crashes/$t-" -print_final_stats=1 2>&1 | tail -4
done
