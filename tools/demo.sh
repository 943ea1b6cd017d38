#!/usr/bin/env bash
# Sets up, builds and runs the main job on the built-in default: ingest the Colin27 T1 MRI
# (mricron-data) into a brick store, verify it and describe it.
# Usage: tools/demo.sh [INPUT]     (default: /usr/share/mricron/templates/ch2.nii.gz)
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
BUILD_DIR=${BUILD_DIR:-build}
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build "$BUILD_DIR" -j "$(nproc)" --target brickray
INPUT=${1:-/usr/share/mricron/templates/ch2.nii.gz}
OUT_DIR="$BUILD_DIR/demo"
mkdir -p "$OUT_DIR"
STORE="$OUT_DIR/$(basename "${INPUT%%.*}").brk"
"$BUILD_DIR/tools/brickray" ingest "$INPUT" -o "$STORE" --force
"$BUILD_DIR/tools/brickray" verify "$STORE"
"$BUILD_DIR/tools/brickray" info "$STORE"
echo "store written to $STORE"
