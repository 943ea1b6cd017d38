#!/usr/bin/env bash
# Sets up, builds and runs the main job on the built-in default: ingest the Colin27 T1 MRI
# (mricron-data) into a brick store, verify it, describe it and render it in several modes
# (GPU raycaster; lavapipe when there is no GPU) to PNGs beside the store.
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
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
NAME=$(basename "${STORE%.brk}")
render() {  # render MODE-NAME ARGS...
    local name=$1
    shift
    "$BUILD_DIR/tools/brickray" render "$STORE" -o "$OUT_DIR/$NAME-$name.png" --size 512x512 "$@"
}
render dvr --mode dvr --shade
render mip --mode mip
render iso --mode iso --shade
render mida --mode mida --gamma 0
render drr --mode drr
render cut --mode dvr --shade --cut-plane 0,-1,0,0 --view anterior --stats "$OUT_DIR/$NAME-cut.json"
render slab-mip --mode mip --slab 0,0,1,10,20 --view superior
echo "store written to $STORE; renders in $OUT_DIR/$NAME-*.png"
