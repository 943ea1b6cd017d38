#!/usr/bin/env bash
# Strong scaling of distributed rendering: the same render at 1, 2, 4 ranks (mpirun), repeats
# each, one JSON line per rank count with the medians of the whole run (process start to
# exit), of the slowest rank's render, of the wait at the barrier and of the composite (IceT's
# own composite time separately), and the bytes every rank read.
# Usage: tools/bench_mpi.sh STORE [RANKS="1 2 4"] [REPEATS=3] -- render flags...
# e.g.   tools/bench_mpi.sh build/demo/ch2better.brk "1 2 4" 3 -- --size 512x512 --tf docs/tf-colour-05mm.json
set -euo pipefail
store=$1
ranks=${2:-"1 2 4"}
repeats=${3:-3}
shift 3 || true
[ "${1:-}" = "--" ] && shift
BR=${BRICKRAY:-build/tools/brickray}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
for n in $ranks; do
  for r in $(seq "$repeats"); do
    t0=$(date +%s.%N)
    mpirun --oversubscribe --allow-run-as-root --bind-to none -np "$n" "$BR" render "$store" \
      -o "$tmp/img.png" -q --stats "$tmp/s_${n}_$r.json" "$@"
    t1=$(date +%s.%N)
    echo "$t0 $t1" > "$tmp/t_${n}_$r.txt"
  done
  python3 - "$tmp" "$n" "$repeats" <<'PY'
import json, statistics, sys
tmp, n, reps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
runs = []
for r in range(1, reps + 1):
    s = json.load(open(f"{tmp}/s_{n}_{r}.json"))
    t0, t1 = map(float, open(f"{tmp}/t_{n}_{r}.txt").read().split())
    runs.append((s, (t1 - t0) * 1000))
med = lambda xs: round(statistics.median(xs), 1)
s0 = runs[-1][0]
print(json.dumps({
    "ranks": n, "repeats": reps, "image": s0["image"], "mode": s0["mode"],
    "wall_ms": med([w for _, w in runs]),
    "render_ms_slowest_rank": med([s["mpi"]["render_ms_max"] for s, _ in runs]),
    "composite_ms": med([s["mpi"]["composite_ms"] for s, _ in runs]),
    "icet_composite_ms": med([s["mpi"]["icet_composite_ms"] for s, _ in runs]),
    "wait_ms_max": med([max(r["wait_ms"] for r in s["ranks"]) for s, _ in runs]),
    "bytes_read_per_rank": [r["paging"]["bytes_read"] for r in s0["ranks"]],
    "redrawn_pixels_per_rank": [r["redrawn_pixels"] for r in s0["ranks"]],
    "composite": s0["mpi"]["composite"]}))
PY
done
