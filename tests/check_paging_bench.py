#!/usr/bin/python3
"""Runs `brickray bench paging` on a store and checks the paging contract on its JSON:
the view converges (misses reach zero) within a bounded number of frames after the camera
stops, the host and GPU budgets are never exceeded, and the process's peak RSS stays under
host budget + GPU budget (on lavapipe GPU memory is host memory) + a fixed overhead.

Usage: check_paging_bench.py BRICKRAY STORE HOST_MIB GPU_MIB OVERHEAD_MIB
(OVERHEAD_MIB < 0 skips the RSS check: sanitizer builds inflate RSS.)
"""
import json
import subprocess
import sys

exe, store, host, gpu, overhead = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
out = subprocess.run([exe, "bench", "paging", store, "--host-budget", f"{host}M", "--gpu-budget",
                      f"{gpu}M", "--size", "64x64", "--path", "fly", "--fly-frames", "24", "--frames", "200"],
                     check=True, capture_output=True, text=True).stdout
j = json.loads(out)
fly = j["flythrough"]
s = fly["stats"]
errors = []
if not (fly["converged"] or fly["saturated"]):
    errors.append("flythrough neither converged nor settled at the budget after the camera stopped")
if fly["settle_frames_after_stop"] > 100:
    errors.append(f"settled only after {fly['settle_frames_after_stop']} frames")
for phase in ("cold", "warm"):
    if not (j[phase]["converged"] or j[phase]["saturated"]):
        errors.append(f"{phase} view did not converge")
if s["host"]["peak_resident_bytes"] > host << 20:
    errors.append("host budget exceeded")
if s["gpu_bytes"] > gpu << 20:
    errors.append("GPU budget exceeded")
rss = j["peak_rss_bytes"] >> 20
if overhead >= 0 and rss > host + gpu + overhead:
    errors.append(f"peak RSS {rss} MiB > {host} + {gpu} + {overhead} MiB")
levels = [l["resident"] for l in s["per_level"]]
if levels[0] == 0:
    errors.append("the flight never needed level 0: the test does not exercise fine paging")
print(f"check_paging_bench: resident per level {levels}, settle {fly['settle_frames_after_stop']} frames, peak RSS {rss} MiB, "
      f"host peak {s['host']['peak_resident_bytes'] >> 20} MiB, GPU {s['gpu_bytes'] >> 20} MiB")
if errors:
    print("check_paging_bench: FAILED: " + "; ".join(errors), file=sys.stderr)
    sys.exit(1)
