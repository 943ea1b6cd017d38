#!/usr/bin/env python3
"""brickray slice against an independent resampling: the same planes (axial, coronal, sagittal
and oblique) sampled from nibabel's reading of Colin27 with numpy trilinear interpolation at
level 0 must match the slice image within 1/255 (8-bit PNGs differ by their rounding only).
Usage: check_slice.py BRICKRAY WORKDIR"""
import os
import subprocess
import sys

import nibabel as nib
import numpy as np
from png8 import read_png

CH2 = "/usr/share/mricron/templates/ch2.nii.gz"


def trilinear(vol, p):
    """vol[x, y, z] at voxel positions p (..., 3); NaN outside the voxel centres' box."""
    d = np.array(vol.shape)
    inside = np.all((p >= 0) & (p <= d - 1), axis=-1)
    q = np.clip(p, 0, d - 1)
    i0 = np.minimum(np.floor(q).astype(int), d - 2)
    f = q - i0
    out = np.zeros(p.shape[:-1])
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                w = (np.where(dx, f[..., 0], 1 - f[..., 0]) * np.where(dy, f[..., 1], 1 - f[..., 1]) *
                     np.where(dz, f[..., 2], 1 - f[..., 2]))
                out += w * vol[i0[..., 0] + dx, i0[..., 1] + dy, i0[..., 2] + dz]
    return np.where(inside, out, np.nan)


def main():
    exe, work = sys.argv[1], sys.argv[2]
    os.makedirs(work, exist_ok=True)
    img = nib.load(CH2)
    vol = np.asanyarray(img.dataobj).astype(np.float64)
    inv = np.linalg.inv(img.affine)
    store = os.path.join(work, "ch2.brk")
    subprocess.run([exe, "ingest", CH2, "-o", store, "--force", "-q"], check=True)
    lo, hi = 0.0, 255.0
    failed = False
    # Each plane: its image axes (right, up) and a point, as slice frames them (README).
    planes = [("axial", ["--plane", "axial", "--at", "12.3"]),
              ("coronal", ["--plane", "coronal", "--at", "-20.6"]),
              ("sagittal", ["--plane", "sagittal", "--at", "31.2"]),
              ("oblique", ["--plane", "0.3,-0.5,0.8,7.5"])]
    for name, args in planes:
        png = os.path.join(work, f"{name}.png")
        r = subprocess.run([exe, "slice", store, *args, "--window", f"{lo},{hi}", "--pixel", "1.3",
                            "--lod-bias", "0.5", "-q", "-o", png], capture_output=True, text=True)
        if r.returncode != 0:
            sys.exit(f"slice {name}: {r.stderr}")
        got = read_png(png)[..., 0].astype(np.float64) / 255
        h, w = got.shape
        # The frame, recomputed from the rule: forward = normal, up = S (A for axial) made
        # orthogonal, right = forward x up; the image covers the volume box on the plane.
        if name == "axial":
            n, up, at = np.array([0, 0, 1.0]), np.array([0, 1.0, 0]), np.array([0, 0, 12.3])
        elif name == "coronal":
            n, up, at = np.array([0, -1.0, 0]), np.array([0, 0, 1.0]), np.array([0, -20.6, 0])
        elif name == "sagittal":
            n, up, at = np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), np.array([31.2, 0, 0])
        else:
            n = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
            up, at = np.array([0, 0, 1.0]), n * 7.5 / np.linalg.norm([0.3, -0.5, 0.8])
        up = up - n * (up @ n)
        up /= np.linalg.norm(up)
        right = np.cross(n, up)
        d = np.array(vol.shape)
        corners = np.array([[x, y, z] for x in (-0.5, d[0] - 0.5) for y in (-0.5, d[1] - 0.5)
                            for z in (-0.5, d[2] - 0.5)])
        world = (img.affine @ np.c_[corners, np.ones(8)].T).T[:, :3]
        centre_vox = (d - 1) / 2
        c0 = (img.affine @ np.append(centre_vox, 1))[:3]
        point = c0.copy()
        if name != "oblique":
            axis = {"axial": 2, "coronal": 1, "sagittal": 0}[name]
            point[axis] = at[axis]
        else:
            point = c0 - n * (n @ c0 - 7.5 / np.linalg.norm([0.3, -0.5, 0.8]))
        rr, uu = (world - point) @ right, (world - point) @ up
        centre = point + right * (rr.min() + rr.max()) / 2 + up * (uu.min() + uu.max()) / 2
        pix = 1.3
        xs = (np.arange(w) - w / 2 + 0.5) * pix
        ys = (h / 2 - np.arange(h) - 0.5) * pix
        pts = centre + xs[None, :, None] * right + ys[:, None, None] * up
        vox = (inv @ np.c_[pts.reshape(-1, 3), np.ones(h * w)].T).T[:, :3].reshape(h, w, 3)
        want = np.clip((trilinear(vol, vox) - lo) / (hi - lo), 0, 1)
        ok_px = ~np.isnan(want)
        err = np.abs(got[ok_px] - want[ok_px]).max() if ok_px.any() else 1.0
        ok = err <= 1.0 / 255 + 1e-9 and ok_px.sum() > 0.2 * h * w
        failed |= not ok
        print(f"{name}: {w}x{h}, {int(ok_px.sum())} pixels inside, max |slice - numpy| "
              f"{err * 255:.2f}/255 {'ok' if ok else 'FAIL'}")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
