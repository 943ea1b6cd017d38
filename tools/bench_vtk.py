#!/usr/bin/env python3
"""VTK's GPU ray cast mapper on the image `brickray bench render` measures (comparison only).

Renders a NIfTI volume with vtkGPUVolumeRayCastMapper (on this machine: Mesa llvmpipe under
Xvfb) with brickray's camera rule (`--view anterior`, orthographic half height), a brickray TF
JSON (points [value, r, g, b, a], alpha per distance_mm) and sample distances given in voxels,
and prints one JSON object: the median frame time per mode and step, and the PSNR (RGB, 8 bit)
of each image against a reference PNG per mode when given (e.g. `brickray render --reference`).
Run under `xvfb-run -a`; needs Debian's python3-vtk9 (not a brickray dependency).

  xvfb-run -a python3 tools/bench_vtk.py ch2better.nii.gz --tf docs/tf-colour-05mm.json \
      --ortho 100 --steps 1,0.5 --modes dvr,mip --ref dvr=ref-dvr.png --ref mip=ref-mip.png
"""
import argparse
import json
import math
import statistics
import sys
import time

import nibabel
import numpy as np
import vtk
from vtk.util import numpy_support


def psnr(a, b):
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10 * math.log10(255.0**2 / mse)


def read_png_rgb(path):
    r = vtk.vtkPNGReader()
    r.SetFileName(path)
    r.Update()
    img = r.GetOutput()
    w, h, _ = img.GetDimensions()
    a = numpy_support.vtk_to_numpy(img.GetPointData().GetScalars()).reshape(h, w, -1)
    return a[::-1, :, :3]  # VTK's rows run bottom-up


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("nifti")
    ap.add_argument("--tf", required=True, help="brickray TF JSON")
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--ortho", type=float, required=True, help="half the image height in mm")
    ap.add_argument("--steps", default="1,0.5", help="sample distances in voxels")
    ap.add_argument("--modes", default="dvr,mip")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ref", action="append", default=[], help="MODE=PNG reference image")
    ap.add_argument("--save", default="", help="write each image to PREFIX-MODE-STEP.png")
    ap.add_argument("--also", action="append", default=[],
                    help="MODE=PNG: another renderer's image, scored against the same reference")
    a = ap.parse_args()
    w, h = (int(x) for x in a.size.split("x"))
    refs = {}
    for r in a.ref:
        mode, path = r.split("=", 1)
        refs[mode] = read_png_rgb(path)

    img = nibabel.load(a.nifti)
    aff = img.affine
    if np.count_nonzero(aff[:3, :3] - np.diag(np.diag(aff[:3, :3]))) or np.any(np.diag(aff)[:3] <= 0):
        sys.exit(f"{a.nifti}: only axis-aligned affines with positive spacing are supported here")
    data = np.asarray(img.dataobj)
    while data.ndim > 3:
        data = data[..., 0]
    spacing = np.diag(aff)[:3]
    origin = aff[:3, 3]
    vimg = vtk.vtkImageData()
    vimg.SetDimensions(*data.shape)
    vimg.SetSpacing(*spacing)
    vimg.SetOrigin(*origin)
    arr = numpy_support.numpy_to_vtk(np.ascontiguousarray(data.transpose(2, 1, 0)).ravel(), deep=True)
    vimg.GetPointData().SetScalars(arr)

    tf = json.load(open(a.tf))
    color = vtk.vtkColorTransferFunction()
    opacity = vtk.vtkPiecewiseFunction()
    for v, r, g, b, al in tf["points"]:
        color.AddRGBPoint(v, r, g, b)
        opacity.AddPoint(v, al)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    prop.SetScalarOpacityUnitDistance(tf.get("distance_mm", 1.0))
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()

    mapper = vtk.vtkGPUVolumeRayCastMapper()
    mapper.SetInputData(vimg)
    mapper.SetAutoAdjustSampleDistances(0)
    mapper.SetLockSampleDistanceToInputSpacing(0)
    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    ren = vtk.vtkRenderer()
    ren.SetBackground(0, 0, 0)
    ren.AddVolume(volume)
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(w, h)
    win.AddRenderer(ren)

    # brickray's default camera, --view anterior: from +y, up +z, the whole box in view.
    lo = origin - 0.5 * spacing
    hi = origin + (np.array(data.shape[:3]) - 0.5) * spacing
    c = (lo + hi) / 2
    radius = np.linalg.norm(hi - lo) / 2
    cam = ren.GetActiveCamera()
    cam.ParallelProjectionOn()
    cam.SetParallelScale(a.ortho)
    cam.SetFocalPoint(*c)
    cam.SetPosition(c[0], c[1] + 3 * radius, c[2])
    cam.SetViewUp(0, 0, 1)
    ren.ResetCameraClippingRange()

    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(win)
    grab.SetInputBufferTypeToRGB()
    grab.ReadFrontBufferOff()
    grab.ShouldRerenderOff()  # read what Render() drew; do not draw again

    out = {"renderer": "vtkGPUVolumeRayCastMapper", "vtk": vtk.vtkVersion.GetVTKVersion(),
           "image": [w, h], "repeats": a.repeats, "results": []}
    for step in (float(s) for s in a.steps.split(",")):
        mapper.SetSampleDistance(step * float(min(spacing)))
        for mode in a.modes.split(","):
            if mode == "dvr":
                mapper.SetBlendModeToComposite()
            elif mode == "mip":
                mapper.SetBlendModeToMaximumIntensity()
            else:
                sys.exit(f"--modes: {mode} (dvr, mip)")
            win.Render()  # warm-up: texture upload, shader compilation
            times = []
            for _ in range(a.repeats):
                t0 = time.perf_counter()
                win.Render()
                grab.Modified()
                grab.Update()  # reads the pixels back: the frame is finished
                times.append((time.perf_counter() - t0) * 1e3)
            shot = grab.GetOutput()
            rgb = numpy_support.vtk_to_numpy(shot.GetPointData().GetScalars()).reshape(h, w, 3)[::-1]
            row = {"mode": mode, "step": step, "frame_ms_median": statistics.median(times)}
            if mode in refs:
                row["psnr_db_vs_reference"] = psnr(rgb, refs[mode])
            if a.save:
                wr = vtk.vtkPNGWriter()
                wr.SetFileName(f"{a.save}-{mode}-{step:g}.png")
                wr.SetInputData(shot)
                wr.Write()
            out["results"].append(row)
    out["also"] = []
    for r in a.also:
        mode, path = r.split("=", 1)
        if mode in refs:
            out["also"].append({"mode": mode, "image": path,
                                "psnr_db_vs_reference": psnr(read_png_rgb(path), refs[mode])})
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
