#!/usr/bin/env python3
"""Distributed rendering (mpirun + IceT) against the one-process render of the same scene.

For every case and N in (1, 2, 4) ranks, `mpirun -np N brickray render` must give the image one
process gives: within 1/255 at all but a few pixels and PSNR >= 50 dB (iso: surfaces shaded by
gradients, whose samples move by lavapipe's 8-bit filter weights where ranks hold a brick in
another atlas slot, PSNR >= 50 dB alone). A thin opaque sheet lying on a split plane must show
no seam, seen across it and along it; a fused scene (Colin27 with AAL labels) splits the same
way. Each rank reads about 1/N of what one process reads. A
rank whose store cannot be opened, or a rank killed mid-render, ends every rank with a non-zero
exit within a bounded time and leaves no image.

Usage: check_mpi.py BRICKRAY MPIRUN WORKDIR CH2BETTER_NII BLOBS_STORE"""
import json
import os
import subprocess
import sys
import time

import nibabel as nib
import numpy as np
from mpi_faults import kill_one_rank
from png8 import read_png

BR, MPIRUN, WORK, CH2, BLOBS = sys.argv[1:6]
MPI = [MPIRUN, "--oversubscribe", "--allow-run-as-root", "--bind-to", "none"]
ENV = dict(os.environ, XDG_RUNTIME_DIR=os.environ.get("XDG_RUNTIME_DIR", "/tmp"),
           OMPI_MCA_btl_vader_single_copy_mechanism="none")
os.makedirs(WORK, exist_ok=True)
failures = []


def run(cmd, timeout=300):
    return subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=timeout)


def render(store, args, out, ranks=0, stats=None):
    cmd = [BR, "render"] + (store if isinstance(store, list) else [store]) + ["-o", out, "-q"] + args
    if stats:
        cmd += ["--stats", stats]
    if ranks:
        cmd = MPI + ["-np", str(ranks)] + cmd
    r = run(cmd)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: rc {r.returncode}\n{r.stderr[-2000:]}")


def compare(name, ref, img, iso=False):
    d = np.abs(ref - img).max(axis=2)
    mse = ((ref - img).astype(float) ** 2).mean()
    psnr = 99.0 if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)
    over = int((d > 1).sum())
    ok = psnr >= 50 and (iso or over <= max(2, d.size // 1000))
    print(f"  {name}: max {d.max()}/255, {over} pixels over 1/255, PSNR {psnr:.1f} dB"
          f" {'ok' if ok else 'FAIL'}")
    if not ok:
        failures.append(name)


# ---- Stores ----------------------------------------------------------------------------------
ch2b = os.path.join(WORK, "ch2better.brk")
run([BR, "ingest", CH2, "-o", ch2b, "--force", "-q"]).check_returncode()
# A fused scene: Colin27 1 mm with the AAL atlas's labels (split in Colin27's voxel space).
TEMPLATES = os.path.dirname(CH2)
ch2 = os.path.join(WORK, "ch2.brk")
aal = os.path.join(WORK, "aal.brk")
run([BR, "ingest", os.path.join(TEMPLATES, "ch2.nii.gz"), "-o", ch2, "--force", "-q"]).check_returncode()
run([BR, "ingest", os.path.join(TEMPLATES, "aal.nii.gz"), "-o", aal, "--force", "-q"]).check_returncode()
# A thin opaque sheet on the plane between bricks 1 and 2 along x (the first split of 2 and 4
# ranks over a uniformly stored 128 x 64 x 64 grid), over faint noise that stores every brick.
rng = np.random.default_rng(7)
v = rng.integers(1, 30, size=(128, 64, 64)).astype(np.uint8)
v[63:65, 8:56, 8:56] = 250
sheet_nii = os.path.join(WORK, "sheet.nii")
nib.save(nib.Nifti1Image(v, np.diag([1.0, 1.0, 1.0, 1.0])), sheet_nii)
sheet = os.path.join(WORK, "sheet.brk")
run([BR, "ingest", sheet_nii, "-o", sheet, "--force", "-q"]).check_returncode()

TF = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "docs", "tf-colour-05mm.json")
SIZE = ["--size", "96x96"]
cases = [
    (ch2b, "ch2better dvr shaded", ["--tf", TF, "--shade"], False),
    (ch2b, "ch2better dvr ortho left", ["--tf", TF, "--ortho", "100", "--view", "left"], False),
    (ch2b, "ch2better mip", ["--mode", "mip"], False),
    (ch2b, "ch2better average", ["--mode", "average"], False),
    (ch2b, "ch2better drr", ["--mode", "drr"], False),
    (ch2b, "ch2better iso", ["--mode", "iso"], True),
    (BLOBS, "blobs1024 dvr", ["--tf", "hot", "--view", "superior"], False),
    (BLOBS, "blobs1024 mip", ["--mode", "mip", "--view", "left"], False),
    (sheet, "sheet on the split, across", ["--view", "left", "--ortho", "40", "--shade"], False),
    (sheet, "sheet on the split, along", ["--view", "anterior", "--ortho", "40"], False),
    (sheet, "sheet on the split, oblique", ["--eye", "-150,-60,170", "--look-at", "64,32,32",
                                           "--shade"], False),
    (sheet, "sheet on the split, mip", ["--mode", "mip", "--view", "anterior"], False),
    ([ch2, aal], "fused ch2 + aal labels dvr", ["--labels", "aal", "--select",
                                                "aal=Hippocampus_L,Precentral_R"], False),
    ([ch2, aal], "fused ch2 + aal labels dvr shaded, left", ["--labels", "aal", "--shade",
                                                             "--view", "left"], False),
]
only = os.environ.get("CHECK_MPI_ONLY")
for store, name, args, iso in cases:
    if only and only not in name:
        continue
    print(name)
    one = os.path.join(WORK, "one.png")
    render(store, SIZE + args, one)
    ref = read_png(one)[:, :, :3].astype(np.int32)
    if ref.max() == 0:
        failures.append(name + " (the one-process image is black)")
    for n in (1, 2, 4):
        out = os.path.join(WORK, f"np{n}.png")
        if os.path.exists(out):
            os.remove(out)
        render(store, SIZE + args, out, n)
        compare(f"{name}, {n} ranks", ref, read_png(out)[:, :, :3].astype(np.int32), iso)

# ---- Each rank reads about 1/N ---------------------------------------------------------------
# MIP at level 0 (every stored brick in view is read: no early termination hides the back).
print("bytes read per rank (ch2better mip, level 0)")
READ = ["--mode", "mip", "--lod-bias", "0.25"]
st1 = os.path.join(WORK, "st1.json")
render(ch2b, SIZE + READ, os.path.join(WORK, "a.png"), 1, st1)
one_bytes = json.load(open(st1))["ranks"][0]["paging"]["bytes_read"]
for n in (2, 4):
    stn = os.path.join(WORK, f"st{n}.json")
    render(ch2b, SIZE + READ, os.path.join(WORK, "a.png"), n, stn)
    ranks = json.load(open(stn))["ranks"]
    per = [r["paging"]["bytes_read"] for r in ranks]
    rss = [r["peak_rss_bytes"] for r in ranks]
    # The coarse levels every rank pins and the bricks at region faces: 10% over in all, and
    # no rank above 1.3 / N (the regions balance the stored bytes of the whole volume).
    ok = len(per) == n and max(per) <= 1.3 * one_bytes / n and sum(per) <= 1.1 * one_bytes
    print(f"  {n} ranks: {per} of {one_bytes} (peak RSS {rss}) {'ok' if ok else 'FAIL'}")
    if not ok:
        failures.append(f"bytes per rank at {n} ranks")

# ---- Faults ----------------------------------------------------------------------------------
print("faults")
out = os.path.join(WORK, "fault.png")
if os.path.exists(out):
    os.remove(out)
# Rank 1 cannot open its store (a node without the file system): every rank ends, non-zero.
cmd = MPI + ["-np", "1", BR, "render", ch2b, "-o", out, "-q"] + SIZE + [":", "-np", "1", BR,
                                                                          "render",
                                                                          ch2b + ".missing",
                                                                          "-o", out, "-q"] + SIZE
t0 = time.time()
r = run(cmd, timeout=120)
ok = r.returncode != 0 and not os.path.exists(out) and "missing" in r.stderr
print(f"  unreadable store on rank 1: rc {r.returncode} in {time.time() - t0:.1f} s"
      f" {'ok' if ok else 'FAIL'}")
if not ok:
    failures.append("unreadable store on one rank")
    print(r.stderr[-1500:])
# A rank killed while rendering: mpirun ends the rest, non-zero, in bounded time.
cmd = MPI + ["-np", "2", BR, "render", BLOBS, "-o", out, "-q", "--size", "256x256", "--tf",
             "hot", "--max-frames", "400"]
rc, after, killed = kill_one_rank(cmd, ENV)
ok = killed and rc not in (0, None) and not os.path.exists(out)
print(f"  rank killed: rc {rc} {after:.1f} s after the kill {'ok' if ok else 'FAIL'}")
if not ok:
    failures.append("killed rank")
# What cannot be composited exactly is refused, naming the mode.
r = run(MPI + ["-np", "2", BR, "render", ch2b, "-o", out, "-q", "--mode", "cvp"] + SIZE)
ok = r.returncode != 0 and "--mode cvp" in r.stderr and not os.path.exists(out)
print(f"  cvp refused: rc {r.returncode} {'ok' if ok else 'FAIL'}")
if not ok:
    failures.append("cvp refusal")
r = run(MPI + ["-np", "2", BR, "render", ch2, aal, "--labels", "aal", "--mode", "mip", "-o", out,
               "-q"] + SIZE)
ok = r.returncode != 0 and "--mode mip" in r.stderr and not os.path.exists(out)
print(f"  fused mip refused: rc {r.returncode} {'ok' if ok else 'FAIL'}")
if not ok:
    failures.append("fused mip refusal")

if failures:
    print("FAILED:", failures)
    sys.exit(1)
print("all distributed renders match")
