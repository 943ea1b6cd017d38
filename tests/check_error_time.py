#!/usr/bin/python3
"""Runs `brickray bench error-time` small and checks its outputs: CSV, JSON and PNG exist; every
knob is swept; errors are finite and ordered where physics says so (a finer step or level 0 is
never worse than a coarse one by much; LOD bias 8 is worse than 0); the Pareto front is
non-empty and no front point is dominated.

Usage: check_error_time.py BRICKRAY STORE OUT_PREFIX
"""
import csv
import json
import math
import os
import subprocess
import sys

exe, store, out = sys.argv[1], sys.argv[2], sys.argv[3]
subprocess.run([exe, "-q", "bench", "error-time", store, "--out", out, "--size", "48x48",
                "--repeats", "1"], check=True)
errors = []
for ext in ("csv", "json", "png"):
    if not os.path.getsize(f"{out}.{ext}") > 0:
        errors.append(f"{out}.{ext} missing or empty")
rows = list(csv.DictReader(open(f"{out}.csv")))
j = json.load(open(f"{out}.json"))
if len(rows) != len(j["results"]):
    errors.append("CSV and JSON disagree")
knobs = {r["knob"] for r in rows}
for k in ("step", "lod_bias", "ert", "interp", "classify", "gpu_budget"):
    if k not in knobs:
        errors.append(f"knob {k} not swept")
for r in rows:
    for f in ("frame_ms_median", "rmse", "psnr_db", "ssim", "max_abs"):
        if not math.isfinite(float(r[f])):
            errors.append(f"{r['knob']}={r['value']}: {f} is {r[f]}")
    if not 0 <= float(r["ssim"]) <= 1.0001:
        errors.append(f"{r['knob']}={r['value']}: SSIM {r['ssim']}")
psnr = {(r["knob"], r["value"]): float(r["psnr_db"]) for r in rows}
if not psnr[("lod_bias", "0")] > psnr[("lod_bias", "8")]:
    errors.append("LOD bias 8 is not worse than 0")
if not psnr[("step", "0.125")] > psnr[("step", "4")] - 0.5:
    errors.append("step 4 is better than step 0.125")
if not psnr[("ert", "1")] >= psnr[("ert", "0.8")]:
    errors.append("early termination at 0.8 beats none")
front = [r for r in rows if r["pareto"] == "1"]
if not front:
    errors.append("empty Pareto front")
for p in front:
    for q in rows:
        if (float(q["frame_ms_median"]) < float(p["frame_ms_median"]) and
                float(q["rmse"]) < float(p["rmse"])):
            errors.append(f"front point {p['knob']}={p['value']} is dominated by {q['knob']}={q['value']}")
for e in errors:
    print("FAIL:", e)
print(f"{len(rows)} settings, {len(front)} on the Pareto front")
sys.exit(1 if errors else 0)
