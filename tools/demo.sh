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
# Fusion (with the default input): the AAL atlas as labels, a PET-like 2 mm volume offset by
# its own affine, drawn as a MIP overlay over the anatomy.
if [[ $# -eq 0 ]]; then
    B="$BUILD_DIR/tools/brickray"
    "$B" ingest /usr/share/mricron/templates/aal.nii.gz -o "$OUT_DIR/aal.brk" --force -q
    "$B" ingest "synthetic:pet?dims=91x109x91&spacing=2x2x2&origin=-87,-126,-70&dtype=uint16" \
        -o "$OUT_DIR/pet.brk" --force -q
    "$B" render "$STORE" "$OUT_DIR/aal.brk" --labels aal \
        --select aal=Hippocampus_L,Hippocampus_R,Precentral_L,Precentral_R \
        --label-opacity aal=0.9 --weight "$NAME=0.12" --shade --view left --size 512x512 \
        -o "$OUT_DIR/$NAME-aal.png"
    "$B" render "$STORE" "$OUT_DIR/aal.brk" --labels aal --outline aal --weight "$NAME=0.15" \
        --slab 0,0,1,10,6 --view superior --size 512x512 -o "$OUT_DIR/$NAME-aal-outline.png"
    "$B" render "$STORE" "$OUT_DIR/pet.brk" --overlay pet=mip --weight pet=0.85 --shade \
        --size 512x512 -o "$OUT_DIR/$NAME-pet.png"
fi
echo "store written to $STORE; renders in $OUT_DIR/$NAME-*.png"
