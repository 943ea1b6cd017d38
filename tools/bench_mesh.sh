#!/usr/bin/env bash
# Out-of-core meshing: `brickray mesh` of a sphere in a 1024^3 store under --memory-budget,
# timed with its peak RSS and the process's own baseline RSS (a 64^3 store), and the surface's
# topology and measures against the analytic sphere. Prints one JSON object.
#   tools/bench_mesh.sh [BRICKRAY] [DIMS] [RADIUS] [BUDGET]
set -euo pipefail
exe=${1:-build/tools/brickray}
dims=${2:-1024}
radius=${3:-256}
budget=${4:-256M}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
"$exe" ingest "synthetic:sphere?dims=${dims}x${dims}x${dims}&radius=${radius}" -o "$dir/s.brk" -q
"$exe" ingest "synthetic:sphere?dims=64x64x64&radius=20" -o "$dir/small.brk" -q
rss() { /usr/bin/time -f '%M %e' "$@" 2>&1 >/dev/null | tail -1; }
read -r base_kb _ < <(rss "$exe" mesh "$dir/small.brk" --iso 127.5 -o "$dir/small.ply" -q)
/usr/bin/time -f '%M %e' -o "$dir/time" "$exe" mesh "$dir/s.brk" --iso 127.5 -o "$dir/s.ply" \
  --memory-budget "$budget" --json -q > "$dir/mesh.json"
read -r kb secs < "$dir/time"
python3 - "$dir/mesh.json" "$dims" "$radius" "$budget" "$kb" "$base_kb" "$secs" <<'PY'
import json, math, sys
m = json.load(open(sys.argv[1]))["surfaces"][0]
dims, r = int(sys.argv[2]), float(sys.argv[3])
print(json.dumps({
    "dims": dims, "radius_voxels": r, "memory_budget": sys.argv[4],
    "seconds": float(sys.argv[7]), "peak_rss_mib": int(sys.argv[5]) / 1024,
    "baseline_rss_mib": int(sys.argv[6]) / 1024,
    "triangles": m["triangles"], "vertices": m["vertices"],
    "boundary_edges": m["boundary_edges"], "non_manifold_edges": m["non_manifold_edges"],
    "euler": m["euler"],
    "area_vs_sphere": m["area_mm2"] / (4 * math.pi * r * r),
    "volume_vs_sphere": m["volume_mm3"] / (4 / 3 * math.pi * r ** 3)}, indent=1))
PY
