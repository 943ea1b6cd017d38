#!/usr/bin/env bash
# Ingest benchmark: `brickray ingest` against merely reading the same bytes, both cold (the
# input evicted from the page cache before each run with posix_fadvise(DONTNEED); the read is
# `dd iflag=direct`), and peak RSS under --memory-budget; beside them the disk's floor for the
# output, writing as many bytes as the store holds (`dd oflag=direct conv=fsync` of zeros).
# Prints JSON (also written to $BENCH_DIR/ingest.json). Medians over REPEATS runs.
# Usage: tools/bench_ingest.sh [SIZE]    (SIZE of the generated cube, default 1024)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
BENCH_DIR=${BENCH_DIR:-$BUILD_DIR/bench}
REPEATS=${REPEATS:-3}
SIZE=${1:-1024}
BR="$BUILD_DIR/tools/brickray"
[ -x "$BR" ] || { echo "build first: tools/test.sh or tools/demo.sh" >&2; exit 1; }
mkdir -p "$BENCH_DIR"
CH2=/usr/share/mricron/templates/ch2.nii.gz
RAW="$BENCH_DIR/ml${SIZE}_u16.raw"
if [ ! -f "$RAW" ]; then
  echo "generating $RAW" >&2
  "$BR" generate "synthetic:marschner-lobb?dims=${SIZE}x${SIZE}x${SIZE}&dtype=uint16" -o "$RAW" -q
fi

evict() { python3 -c 'import os,sys; fd=os.open(sys.argv[1], os.O_RDONLY); os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED); os.close(fd)' "$1"; }
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
timeit() {  # seconds of one run of "$@"
  local t0 t1; t0=$(date +%s.%N); "$@" >/dev/null 2>&1; t1=$(date +%s.%N)
  echo "$t1 - $t0" | bc -l
}
bench_case() {  # name input budget codec [ingest flags...]
  local name=$1 input=$2 budget=$3 codec=$4; shift 4
  local cat_s zcat_s="null" runs=() rss=() json
  cat_s=$(for _ in $(seq "$REPEATS"); do
            evict "$input"; timeit dd if="$input" of=/dev/null bs=8M iflag=direct; done | median)
  if [[ "$input" == *.gz ]]; then
    zcat_s=$(for _ in $(seq "$REPEATS"); do evict "$input"; timeit zcat "$input"; done | median)
  fi
  for _ in $(seq "$REPEATS"); do
    evict "$input"
    json=$("$BR" ingest "$input" -o "$BENCH_DIR/bench.brk" --force -q --json \
           --memory-budget "$budget" --compress "$codec" "$@")
    runs+=("$(echo "$json" | python3 -c 'import json,sys; print(json.load(sys.stdin)["seconds"])')")
    rss+=("$(echo "$json" | python3 -c 'import json,sys; print(json.load(sys.stdin)["peak_rss_bytes"])')")
  done
  local ingest_s peak store_bytes write_s
  ingest_s=$(printf '%s\n' "${runs[@]}" | median)
  peak=$(printf '%s\n' "${rss[@]}" | sort -g | tail -1)
  # The floor the disk sets: writing the store's bytes in 8 MiB direct writes, synced.
  store_bytes=$(echo "$json" | python3 -c 'import json,sys; print(json.load(sys.stdin)["file_bytes"])')
  write_s=$(for _ in $(seq "$REPEATS"); do
              timeit dd if=/dev/zero of="$BENCH_DIR/write-floor" bs=8M oflag=direct conv=fsync \
                count=$(( (store_bytes + 8388607) / 8388608 ))
              rm -f "$BENCH_DIR/write-floor"; done | median)
  python3 - "$name" "$input" "$budget" "$codec" "$cat_s" "$zcat_s" "$ingest_s" "$peak" "$json" \
    "$write_s" <<'PY'
import json, os, sys
name, inp, budget, codec, cat_s, zcat_s, ingest_s, peak, last, write_s = sys.argv[1:]
j = json.loads(last)
dense = j["dense_bytes"]
out = {
    "case": name, "input": inp, "input_bytes": os.path.getsize(inp), "dense_bytes": dense,
    "dims": j["dims"], "dtype": j["dtype"], "memory_budget": budget, "codec": codec,
    "cold_read_s": float(cat_s), "zcat_s": None if zcat_s == "null" else float(zcat_s),
    "ingest_s_median": float(ingest_s),
    "ingest_MBps": dense / 2**20 / float(ingest_s),
    "cold_read_MBps": os.path.getsize(inp) / 2**20 / max(float(cat_s), 1e-9),
    "ingest_over_cold_read": float(ingest_s) / max(float(cat_s), 1e-9),
    "store_write_floor_s": float(write_s),
    "write_floor_over_cold_read": float(write_s) / max(float(cat_s), 1e-9),
    "ingest_over_write_floor": float(ingest_s) / max(float(write_s), 1e-9),
    "peak_rss_MiB": int(peak) / 2**20, "store_bytes": j["file_bytes"],
    "bricks_stored": j["bricks_stored"], "bricks_empty": j["bricks_empty"],
    "stage_seconds_last_run": j.get("stage_seconds"),
}
print(json.dumps(out))
PY
}
{
  echo "["
  bench_case ch2 "$CH2" 256M lz4; echo ","
  bench_case "ml${SIZE}_uint16" "$RAW" 256M lz4 --dims "$SIZE,$SIZE,$SIZE" --dtype uint16; echo ","
  bench_case "ml${SIZE}_uint16_blosc" "$RAW" 256M blosc --dims "$SIZE,$SIZE,$SIZE" --dtype uint16
  echo ","
  bench_case "ml${SIZE}_uint16_nocompress" "$RAW" 256M none --dims "$SIZE,$SIZE,$SIZE" --dtype uint16
  echo "]"
} | tee "$BENCH_DIR/ingest.json"
rm -f "$BENCH_DIR/bench.brk"
echo "host: $(nproc) cores; results in $BENCH_DIR/ingest.json" >&2
