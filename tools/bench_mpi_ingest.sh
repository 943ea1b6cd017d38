#!/usr/bin/env bash
# Strong scaling of distributed ingest: the same ingest at 1, 2, 4 ranks (mpirun), repeats each,
# one JSON line per rank count with the median wall time (process start to exit), the store's
# own seconds, the slowest rank, the source bytes each rank read, and whether the store equals
# the one-process store (index and bricks).
# Usage: tools/bench_mpi_ingest.sh INPUT [RANKS="1 2 4"] [REPEATS=3] -- ingest flags...
# e.g.   tools/bench_mpi_ingest.sh vol.raw "1 2 4" 3 -- --dims 512,512,512 --dtype uint16
set -euo pipefail
input=$1
ranks=${2:-"1 2 4"}
repeats=${3:-3}
shift 3 || true
[ "${1:-}" = "--" ] && shift
BR=${BRICKRAY:-build/tools/brickray}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
export OMPI_MCA_btl_vader_single_copy_mechanism=none
"$BR" ingest "$input" -o "$tmp/one.brk" -q "$@"
for n in $ranks; do
  for r in $(seq "$repeats"); do
    t0=$(date +%s.%N)
    mpirun --oversubscribe --allow-run-as-root --bind-to none -np "$n" "$BR" ingest "$input" \
      -o "$tmp/out.brk" --force -q --json "$@" > "$tmp/s_${n}_$r.json"
    t1=$(date +%s.%N)
    echo "$t0 $t1" > "$tmp/t_${n}_$r.txt"
  done
  python3 - "$tmp" "$n" "$repeats" <<'PY'
import json, statistics, struct, sys
tmp, n, reps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
def body(path):
    b = open(path, "rb").read()
    io, isz = struct.unpack_from("<QQ", b, 32)
    return b[io:len(b) - 16]  # index and bricks; the trailer checksum covers the creation time
runs = []
for r in range(1, reps + 1):
    s = json.load(open(f"{tmp}/s_{n}_{r}.json"))
    t0, t1 = map(float, open(f"{tmp}/t_{n}_{r}.txt").read().split())
    runs.append((s, (t1 - t0) * 1000))
med = lambda xs: round(statistics.median(xs), 1)
s0 = runs[-1][0]
per = s0.get("mpi", {}).get("per_rank", [{"seconds": s0["seconds"],
                                          "source_bytes_read": s0["source_bytes_read"]}])
print(json.dumps({
    "ranks": n, "repeats": reps, "dims": s0["dims"], "dtype": s0["dtype"],
    "wall_ms": med([w for _, w in runs]),
    "ingest_ms": med([s["seconds"] * 1000 for s, _ in runs]),
    "slowest_rank_ms": med([max(r["seconds"] for r in s.get("mpi", {}).get("per_rank", [{"seconds": s["seconds"]}])) * 1000 for s, _ in runs]),
    "source_bytes_read_per_rank": [r["source_bytes_read"] for r in per],
    "file_bytes": s0["file_bytes"],
    "equal_to_one_process": body(f"{tmp}/out.brk") == body(f"{tmp}/one.brk")}))
PY
done
