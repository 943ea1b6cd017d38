#!/usr/bin/env python3
"""brickray register against known transforms (issue 19's cases): ch2 against a copy of itself
moved rigidly; against a synthetic second modality (a non-monotonic intensity remapping of ch2
with noise) moved rigidly; ch2better (0.5 mm) against ch2 (1 mm), which are published aligned;
a known anisotropic scaling with --dof 9. The moved copies are the same voxels under a changed
affine, written with nibabel. Prints one JSON line per case (errors, seconds, peak RSS).
Usage: check_registration.py BRICKRAY WORKDIR"""
import json
import os
import subprocess
import sys

import nibabel as nib
import numpy as np

TEMPLATES = "/usr/share/mricron/templates"


def rot(axis, deg):
    t = np.radians(deg)
    c, s = np.cos(t), np.sin(t)
    r = np.eye(4)
    i, j = [(1, 2), (0, 2), (0, 1)][axis]
    r[i, i] = r[j, j] = c
    r[i, j], r[j, i] = -s, s
    return r


def about(m, centre):
    a, b = np.eye(4), np.eye(4)
    a[:3, 3], b[:3, 3] = centre, -np.asarray(centre)
    return a @ m @ b


def run(exe, *args):
    r = subprocess.run([exe, *args], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"brickray {' '.join(args)} failed: {r.stderr}")
    return r.stdout


def errors(reg, truth, centre):
    """Angle (degrees) and displacement at the centre (mm) of reg @ truth, which is the identity
    when the registration undid the known motion; and its largest linear deviation."""
    e = reg @ truth
    angle = float(np.degrees(np.arccos(np.clip((np.trace(e[:3, :3]) - 1) / 2, -1, 1))))
    c = np.append(centre, 1.0)
    disp = float(np.linalg.norm((e @ c)[:3] - c[:3]))
    return angle, disp, float(np.abs(e[:3, :3] - np.eye(3)).max())


def main():
    exe, work = sys.argv[1], sys.argv[2]
    os.makedirs(work, exist_ok=True)
    ch2 = nib.load(f"{TEMPLATES}/ch2.nii.gz")
    data = np.asanyarray(ch2.dataobj)
    a = ch2.affine
    centre = (a @ np.append((np.array(data.shape) - 1) / 2, 1))[:3]
    fixed = os.path.join(work, "ch2.brk")
    run(exe, "ingest", f"{TEMPLATES}/ch2.nii.gz", "-o", fixed, "--force", "-q")

    rng = np.random.default_rng(7)
    rigid = np.eye(4)
    rigid[:3, 3] = [17.3, -11.9, 4.4]
    rigid = rigid @ about(rot(0, 13.7) @ rot(1, -9.3) @ rot(2, 6.1), centre)
    rigid2 = np.eye(4)
    rigid2[:3, 3] = [-8.6, 14.2, -12.7]
    rigid2 = rigid2 @ about(rot(0, -6.4) @ rot(1, 11.8) @ rot(2, -14.2), centre)
    scaling = np.eye(4)
    scaling[:3, 3] = [3.1, -2.2, 5.4]
    scaling = scaling @ about(np.diag([1.06, 0.95, 1.03, 1.0]), centre)
    # A second "modality": bright where ch2 is mid-grey, dark at both ends, noisy.
    v = data.astype(np.float64)
    remap = 180 * np.sin(np.pi * v / 140) ** 2 + rng.normal(0, 6, v.shape)
    remap = np.clip(remap, 0, 255).astype(np.uint8)

    cases = [
        ("rigid", data, rigid, ["--dof", "6"], 1.0, 1.0, None),
        ("second_modality", remap, rigid2, ["--dof", "6"], 2.0, 2.0, None),
        ("scaling", data, scaling, ["--dof", "9"], None, 1.0, 0.01),
    ]
    failed = False
    for name, vox, truth, extra, max_deg, max_mm, max_lin in cases:
        src = os.path.join(work, f"{name}.nii.gz")
        nib.save(nib.Nifti1Image(vox, truth @ a), src)
        moving = os.path.join(work, f"{name}.brk")
        run(exe, "ingest", src, "-o", moving, "--force", "-q")
        out = os.path.join(work, f"{name}.txt")
        j = json.loads(run(exe, "register", fixed, moving, "-o", out, "--json", "-q", *extra))
        reg = np.loadtxt(out)
        angle, disp, lin = errors(reg, truth, centre)
        ok = disp <= max_mm and (max_deg is None or angle <= max_deg) and (
            max_lin is None or lin <= max_lin)
        failed |= not ok
        print(json.dumps({"case": name, "angle_deg": round(angle, 4), "centre_mm": round(disp, 4),
                          "linear_dev": round(lin, 5), "seconds": round(j["seconds"], 2),
                          "peak_rss_mib": round(j["peak_rss_bytes"] / 2**20, 1),
                          "iterations": len(j["steps"]), "ok": ok}))

    # ch2better and ch2 are published aligned: the registration stays at the identity.
    better = os.path.join(work, "ch2better.brk")
    run(exe, "ingest", f"{TEMPLATES}/ch2better.nii.gz", "-o", better, "--force", "-q")
    out = os.path.join(work, "better.txt")
    j = json.loads(run(exe, "register", fixed, better, "-o", out, "--json", "-q"))
    angle, disp, lin = errors(np.loadtxt(out), np.eye(4), centre)
    ok = disp <= 1.0
    failed |= not ok
    print(json.dumps({"case": "ch2better_onto_ch2", "angle_deg": round(angle, 4),
                      "centre_mm": round(disp, 4), "seconds": round(j["seconds"], 2),
                      "peak_rss_mib": round(j["peak_rss_bytes"] / 2**20, 1), "ok": ok}))
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
