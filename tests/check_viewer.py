#!/usr/bin/python3
"""Runs `brickray view` with scripts under Xvfb and checks the viewer's contract:

- frames are presented (window mode), and each screenshot is not empty and matches the headless
  `brickray render` of the same camera within the raycaster's bound (max |diff| <= 2/255 or
  PSNR >= 45 dB; both draw the converged view from the same pyramid);
- with an artificial loader delay (100 ms per brick by default) no frame waits for a load: every
  frame after the first stays under 4x the delay, the first (which also creates the pipelines)
  under the time its pending loads take (a frame that waited for its bricks would take the
  whole batch, seconds), many frames are drawn while loads are pending, and the view still
  converges to the same image;
- the quad layout (3D + axial, coronal, sagittal through one crosshair): each presented slice
  view equals `brickray slice` of its plane through the crosshair off the crosshair's lines,
  a click in the axial view moves the crosshair under the cursor, and the 3D view is drawn.

- pipelined frames (the next drawn while the last is presented) are the images of sequential
  ones, frame for frame.

Usage: check_viewer.py BRICKRAY WORKDIR ch2 STORE | blobs STORE | delay STORE [DELAY_MS] |
       quad STORE | pipeline STORE
(sanitizer builds pass a longer delay: their frames are slower)
"""
import json
import math
import os
import subprocess
import sys

import png8

exe, work, case, store = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
os.makedirs(work, exist_ok=True)
SIZE = "128x128"
errors = []


def read_png(path):
    """8-bit RGB/RGBA PNG -> (w, h, list of RGB tuples)."""
    a = png8.read_png(path)
    h, w = a.shape[:2]
    return w, h, [tuple(int(v) for v in p[:3]) for p in a.reshape(-1, a.shape[2])]


def compare(shot, ref, what):
    w, h, a = read_png(shot)
    w2, h2, b = read_png(ref)
    if (w, h) != (w2, h2):
        errors.append(f"{what}: screenshot {w}x{h}, headless {w2}x{h2}")
        return
    lit = sum(1 for p in a if max(p) > 10)
    se, mx = 0.0, 0
    for p, q in zip(a, b):
        for c in range(3):
            d = abs(p[c] - q[c])
            mx = max(mx, d)
            se += (d / 255.0) ** 2
    psnr = 10 * math.log10(len(a) * 3 / se) if se > 0 else 200
    print(f"{what}: {lit} lit pixels, max {mx}/255, PSNR {psnr:.1f} dB vs headless render")
    if lit < 0.05 * len(a):
        errors.append(f"{what}: screenshot nearly empty ({lit} lit pixels)")
    if not (mx <= 2 or psnr >= 45):
        errors.append(f"{what}: max {mx}/255, PSNR {psnr:.1f} dB against the headless render")


def view(script, name, extra=(), size=SIZE):
    path = os.path.join(work, name + ".json")
    with open(path, "w") as f:
        json.dump({"steps": script}, f)
    stats = os.path.join(work, name + "-frames.json")
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 640x480x24", exe, "view", store, "--script", path,
           "--size", size, "--frame-stats", stats, "-q", *extra]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr.strip()}")
    return json.load(open(stats))


def headless(step, out):
    cmd = [exe, "render", store, "-o", out, "--size", SIZE, "-q"]
    if "view" in step:
        cmd += ["--view", step["view"]]
    for key, flag in (("eye", "--eye"), ("look_at", "--look-at"), ("up", "--up")):
        if key in step:
            cmd += [flag, ",".join(str(v) for v in step[key])]
    subprocess.run(cmd, check=True)


def check_session(script, name, extra=()):
    j = view(script, name, extra)
    s = j["summary"]
    print(f"{name}: {s['frames']} frames, {s['presented']} presented, median "
          f"{s['median_frame_ms']:.1f} ms, longest {s['max_frame_ms']:.1f} ms")
    if s["presented"] != s["frames"] or s["frames"] == 0:
        errors.append(f"{name}: {s['presented']} of {s['frames']} frames presented")
    for i, step in enumerate(script):
        if "screenshot" in step:
            ref = step["screenshot"].replace(".png", "-headless.png")
            headless(step, ref)
            compare(step["screenshot"], ref, f"{name} step {i}")
    return j


def shot(name):
    return os.path.join(work, name + ".png")


if case == "ch2":
    check_session([
        {"view": "anterior", "hold": 200, "screenshot": shot("ch2-front")},
        {"eye": [320, 280, 120], "look_at": [0, -18, 18], "up": [0, 0, 1], "frames": 8,
         "hold": 200, "screenshot": shot("ch2-orbit")},
        # Fly inside the head (the eye in the volume).
        {"eye": [0, -40, 20], "look_at": [0, 60, 20], "up": [0, 0, 1], "frames": 8,
         "hold": 200, "screenshot": shot("ch2-inside")},
    ], "ch2")
elif case == "blobs":
    check_session([
        {"view": "anterior", "hold": 200, "screenshot": shot("blobs-front")},
        {"eye": [512, -200, 512], "look_at": [512, 512, 512], "up": [0, 0, 1], "frames": 10,
         "hold": 200, "screenshot": shot("blobs-near")},
    ], "blobs")
elif case == "delay":
    delay_ms = int(sys.argv[5]) if len(sys.argv) > 5 else 100
    script = [{"view": "anterior", "hold": 2000, "screenshot": shot("delay-front")}]
    j = check_session(script, "delay", ["--loader-delay-us", str(delay_ms * 1000)])
    frames = j["frames"]
    pending = sum(1 for f in frames if f["loads_pending"] > 0)
    # The first frame also creates the pipelines (up to a second on a busy host): it is held
    # to 3/4 of the wait for its own loads (the bricks pending after it, read by 2 loader
    # threads), every later frame to 4 delays.
    first = frames[0]["frame_ms"]
    first_bound = max(4 * delay_ms, 0.75 * frames[0]["loads_pending"] / 2 * delay_ms)
    longest = max((f["frame_ms"] for f in frames[1:]), default=0)
    print(f"delay {delay_ms} ms/brick: {len(frames)} frames, {pending} with loads pending, "
          f"first {first:.1f} ms (bound {first_bound:.0f} ms), longest after it {longest:.1f} ms, "
          f"converged {j['summary']['converged_at_end']}")
    if first > first_bound:
        errors.append(f"the first frame took {first:.0f} ms: it waited for its loads")
    if longest > 4 * delay_ms:
        errors.append(f"a frame took {longest:.0f} ms: it waited for loads")
    # A frame's set-up and submission (uploads of finished loads, node tables) never waits
    # for a load either: the device would idle behind it.
    slowest_submit = max((f["submit_ms"] for f in frames[1:]), default=0)
    print(f"slowest submission after the first frame: {slowest_submit:.1f} ms")
    if slowest_submit > delay_ms:
        errors.append(f"a frame's submission took {slowest_submit:.0f} ms: it waited for loads")
    if pending < 10:
        errors.append(f"only {pending} frames drawn while loads were pending")
    if not j["summary"]["converged_at_end"]:
        errors.append("the view did not converge with the slow loader")
elif case == "quad":
    W, H = 400, 300
    script = [
        {"layout": "quad", "view": "anterior", "hold": 200, "screenshot": shot("quad")},
        # Into the axial view (top right): the crosshair moves under the click.
        {"click": [330.5, 60.5], "hold": 200, "screenshot": shot("quad-click")},
        {"hold": 2, "screenshot": shot("quad-ui"), "screenshot_ui": True},
    ]
    j = view(script, "quad", size=f"{W}x{H}")
    s = j["summary"]
    print(f"quad: {s['frames']} frames, {s['presented']} presented, median "
          f"{s['median_frame_ms']:.1f} ms")
    if s["presented"] != s["frames"] or s["frames"] == 0:
        errors.append(f"quad: {s['presented']} of {s['frames']} frames presented")
    for step in (0, 1):
        frame = [f for f in j["frames"] if f["step"] == step][-1]
        a = png8.read_png(script[step]["screenshot"])[:, :, :3].astype(int)
        if a.shape[:2] != (H, W):
            errors.append(f"quad step {step}: screenshot {a.shape[1]}x{a.shape[0]}")
            continue
        for sl in frame["slices"]:
            x0, y0, w, h = sl["rect"]
            ref = os.path.join(work, f"quad-{step}-{sl['plane']}.png")
            subprocess.run([exe, "slice", store, "--plane", sl["plane"], "--at", str(sl["at"]),
                            "--size", f"{w}x{h}", "--annotate", "orientation", "-o", ref, "-q"],
                           check=True)
            b = png8.read_png(ref)[:, :, :3].astype(int)
            got = a[y0:y0 + h, x0:x0 + w]
            cx, cy = (int(math.floor(v)) for v in sl["crosshair_px"])
            keep = [(y, x) for y in range(h) for x in range(w) if x != cx and y != cy]
            diff = max(abs(int(got[y, x, c]) - int(b[y, x, c])) for (y, x) in keep
                       for c in range(3))
            lit = sum(1 for (y, x) in keep if b[y, x].max() > 10)
            print(f"quad step {step} {sl['plane']} at {sl['at']:.2f} mm: max {diff}/255 off the "
                  f"crosshair, {lit} lit pixels")
            if diff > 2:
                errors.append(f"quad step {step} {sl['plane']}: max {diff}/255 against slice")
            if lit < len(keep) // 5:
                errors.append(f"quad step {step} {sl['plane']}: nearly empty")
        x0, y0, w, h = frame["slices"][0]["rect"]
        if step == 1:
            px = frame["slices"][0]["crosshair_px"]
            if abs(px[0] - (330.5 - x0)) > 1e-6 or abs(px[1] - (60.5 - y0)) > 1e-6:
                errors.append(f"quad: the click at (330.5, 60.5) put the crosshair at {px} of "
                              f"the axial view at ({x0}, {y0})")
        lit3d = int((a[:H // 2 - 1, :W // 2 - 1].max(axis=2) > 10).sum())
        if lit3d < (W // 2) * (H // 2) // 20:
            errors.append(f"quad step {step}: the 3D view is nearly empty ({lit3d} lit pixels)")
elif case == "pipeline":
    # The same orbit twice (the second pass finds its bricks resident), pipelined and not:
    # every second-pass frame that asked for nothing and had no load pending in both runs
    # must be the same image (a pipelined frame presented with another frame's camera, or
    # before it was drawn, would differ), and the frames must differ from one another.
    orbit = {"eye": [320, 280, 120], "look_at": [0, -18, 18], "up": [0, 0, 1], "frames": 10}
    script = [{"view": "anterior", "hold": 200}, dict(orbit, hold=200),
              {"view": "anterior", "hold": 200}, dict(orbit, hold=1)]
    runs = {}
    for name, extra in (("pipelined", ()), ("sequential", ("--no-pipeline",))):
        j = view(script, "pipeline-" + name, extra)
        runs[name] = [f for f in j["frames"] if f["step"] == 3 and f["moving"]]
        s = j["summary"]
        print(f"{name}: {s['frames']} frames, {s['presented']} presented, median "
              f"{s['median_frame_ms']:.1f} ms")
        if s["presented"] != s["frames"]:
            errors.append(f"{name}: {s['presented']} of {s['frames']} frames presented")
    a, b = runs["pipelined"], runs["sequential"]
    if len(a) != 10 or len(b) != 10:
        errors.append(f"second orbit: {len(a)} and {len(b)} moving frames, expected 10")
    settled = [(x, y) for x, y in zip(a, b)
               if x["requests"] == y["requests"] == 0 and x["loads_pending"] == y["loads_pending"] == 0]
    same = sum(1 for x, y in settled if x["image_hash"] == y["image_hash"])
    distinct = len({x["image_hash"] for x in a})
    print(f"second orbit: {len(settled)} of {len(a)} frames settled in both runs, {same} identical, "
          f"{distinct} distinct images")
    if len(settled) < len(a) // 2:
        errors.append(f"only {len(settled)} second-orbit frames had all their bricks")
    if same != len(settled):
        errors.append(f"{len(settled) - same} settled frames differ between pipelined and not")
    if distinct < len(a) // 2:
        errors.append(f"the orbit's frames are nearly all the same image ({distinct} distinct)")
else:
    sys.exit(f"unknown case {case}")

for e in errors:
    print("FAIL:", e)
sys.exit(1 if errors else 0)
