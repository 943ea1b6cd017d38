#!/usr/bin/env python3
"""Distributed ingest (`mpirun -np N brickray ingest`) against the one-process ingest.

For every input and N ranks the store must be the one a single process writes: the same index
records (offsets, sizes, codecs, min/max, checksums), the same brick bytes and the same metadata
but for the creation time, and `brickray verify` must pass. Inputs cover the dtypes (uint8 MRI,
float32 with NaN and infinities, uint16 raw, int16 labels with the mode pyramid), codecs, brick
edges, an odd rank count, a volume of one brick and one of two levels (ranks without work), and a
sparse volume whose background the source knows. Each rank reads about 1/N of the source.
Faults: a rank whose input is missing, or a rank killed mid-ingest, ends every rank with a
non-zero exit in bounded time and leaves neither a store nor a temporary file.

Usage: check_mpi_ingest.py BRICKRAY MPIRUN WORKDIR TEMPLATES_DIR"""
import json
import os
import shutil
import struct
import subprocess
import sys
import time

import nibabel as nib
import numpy as np
from mpi_faults import kill_one_rank

BR, MPIRUN, WORK, TEMPLATES = sys.argv[1:5]
MPI = [MPIRUN, "--oversubscribe", "--allow-run-as-root", "--bind-to", "none"]
ENV = dict(os.environ, OMPI_MCA_btl_vader_single_copy_mechanism="none")
shutil.rmtree(WORK, ignore_errors=True)
os.makedirs(WORK)
failures = []


def run(cmd, timeout=300):
    return subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=timeout)


def ingest(src, out, args, ranks=0):
    cmd = [BR, "ingest", src, "-o", out, "--force", "-q", "--json"] + args
    if ranks:
        cmd = MPI + ["-np", str(ranks)] + cmd
    r = run(cmd)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: rc {r.returncode}\n{r.stderr[-2000:]}")
    return json.loads(r.stdout)


def load(path):
    """(metadata without its creation time, index bytes, brick data bytes) of a store."""
    b = open(path, "rb").read()
    meta_off, meta_size, index_off, index_size, file_size = struct.unpack_from("<QQQQQ", b, 16)
    assert file_size == len(b), path
    meta = json.loads(b[meta_off:meta_off + meta_size])
    meta.pop("created")
    data_start = (index_off + index_size + 4095) // 4096 * 4096
    return meta, b[index_off:index_off + index_size], b[data_start:file_size - 16]


def leftovers():
    return [f for f in os.listdir(WORK) if ".partial-" in f or ".part" in f]


def check(name, src, args, rank_counts, balanced=True):
    one = os.path.join(WORK, name + ".brk")
    s1 = ingest(src, one, args)
    ref = load(one)
    for n in rank_counts:
        out = os.path.join(WORK, f"{name}_np{n}.brk")
        s = ingest(src, out, args, ranks=n)
        got = load(out)
        same = [got[0] == ref[0], got[1] == ref[1], got[2] == ref[2]]
        v = run([BR, "verify", out, "-q"])
        per = [r["source_bytes_read"] for r in s["mpi"]["per_rank"]]
        # Each rank reads its share once, and the aprons around its blocks (as the one-process
        # ingest reads its tiles'): 25% over in all (small bricks of a small volume are the
        # worst case), no rank above 1.4 / N of it.
        one_bytes = s1["source_bytes_read"]
        share_ok = len(per) == n and sum(per) <= 1.25 * one_bytes and (
            not balanced or max(per) <= 1.4 * one_bytes / n)
        ok = all(same) and v.returncode == 0 and share_ok and not leftovers()
        print(f"  {name} at {n} ranks: metadata/index/bricks equal {same}, verify rc "
              f"{v.returncode}, source bytes per rank {per} of {one_bytes}, unit level "
              f"{s['mpi']['unit_level']} {'ok' if ok else 'FAIL'}")
        if not ok:
            failures.append(f"{name} at {n} ranks")
            if v.returncode:
                print(v.stdout[-1000:], v.stderr[-1000:])
        os.remove(out)


print("stores equal to one process")
rng = np.random.default_rng(11)
check("ch2better", os.path.join(TEMPLATES, "ch2better.nii.gz"), ["--brick", "16"], [2, 4])
# float32 with NaN, +-Inf and an empty corner, small bricks (5 levels), zstd, 3 ranks.
f = (rng.normal(100, 30, (71, 83, 97))).astype(np.float32)  # z, y, x
f[:20, :30, :40] = 0
f[40, 41, 42] = np.nan
f[50:52, 10, 10] = np.inf
f[60, 60, 5] = -np.inf
fpath = os.path.join(WORK, "float.nii.gz")
nib.save(nib.Nifti1Image(np.ascontiguousarray(f.transpose(2, 1, 0)), np.diag([0.8, 0.9, 1.1, 1])),
         fpath)
check("float", fpath, ["--brick", "8", "--compress", "zstd"], [3])
# uint16 raw, sparse (a noisy slab in zeros), no compression, 4 ranks.
u = np.zeros((100, 150, 200), np.uint16)
u[30:70, 20:130, 50:180] = rng.integers(1, 4000, (40, 110, 130))
rpath = os.path.join(WORK, "slab.raw")
u.tofile(rpath)
check("raw16", rpath, ["--dims", "200,150,100", "--dtype", "uint16", "--brick", "16",
                       "--compress", "none"], [4], balanced=False)
# int16 labels with the mode pyramid.
check("aal", os.path.join(TEMPLATES, "aal.nii.gz"), ["--downsample", "mode"], [2])
# A sparse procedural volume: units the source knows to be empty weigh nothing.
check("blobs", "synthetic:blobs?dims=320x256x288&count=12", [], [2, 4], balanced=False)
# One brick (one level; rank 0 alone has work) and two levels with more ranks than units.
check("one_brick", "synthetic:sphere?dims=20x24x28", [], [4], balanced=False)
check("two_levels", "synthetic:noise?dims=40x36x44", ["--brick", "32"], [3], balanced=False)

# ---- Faults ----------------------------------------------------------------------------------
print("faults")
out = os.path.join(WORK, "fault.brk")
src = os.path.join(TEMPLATES, "ch2better.nii.gz")
cmd = MPI + ["-np", "1", BR, "ingest", src, "-o", out, "-q", ":", "-np", "2", BR, "ingest",
             src + ".missing", "-o", out, "-q"]
t0 = time.time()
r = run(cmd, timeout=120)
time.sleep(0.5)
ok = r.returncode != 0 and not os.path.exists(out) and "missing" in r.stderr and not leftovers()
print(f"  missing input on ranks 1-2: rc {r.returncode} in {time.time() - t0:.1f} s, leftovers "
      f"{leftovers()} {'ok' if ok else 'FAIL'}")
if not ok:
    failures.append("missing input on one rank")
    print(r.stderr[-1500:])
# A rank killed mid-ingest: mpirun ends the rest, non-zero, in bounded time, and the store's
# temporary and the part files go with them. The kill comes the moment a part file exists
# (while the ranks connect: the part files are not yet shared), and 1 s into the build.
cmd = MPI + ["-np", "2", BR, "ingest", "synthetic:noise?dims=512x512x384", "-o", out, "-q",
             "--compress", "zstd"]
for name, when, settle in (("connecting", lambda: bool(leftovers()), 0.0),
                           ("mid-build", None, 1.0)):
    rc, after, killed = kill_one_rank(cmd, ENV, settle=settle, when=when)
    time.sleep(0.5)
    ok = killed and rc not in (0, None) and not os.path.exists(out) and not leftovers()
    print(f"  rank killed {name}: rc {rc} {after:.1f} s after the kill, leftovers {leftovers()} "
          f"{'ok' if ok else 'FAIL'}")
    if not ok:
        failures.append(f"killed rank ({name})")
    for f in leftovers():  # so that the next case is judged on its own
        os.remove(os.path.join(WORK, f))

if failures:
    print("FAILED:", failures)
    sys.exit(1)
print("all distributed ingests match")
