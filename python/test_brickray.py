"""Tests of the Python module (run by ctest as python_module, with PYTHONPATH=build/python and
BRICKRAY_EXE naming the CLI): numpy in and out, the CLI's image of the same scene byte for byte,
renderers keeping their caches, errors as exceptions, progress callbacks, and the GIL released
during work."""
import os
import shutil
import subprocess
import tempfile
import threading
import time
import unittest

import numpy as np

import brickray

EXE = os.environ.get("BRICKRAY_EXE", "brickray")
CH2 = "/usr/share/mricron/templates/ch2.nii.gz"


def phantom():
    """A 40x48x56 (z, y, x) uint16 volume: a bright ball with a gradient, in a dim slab."""
    z, y, x = np.mgrid[0:40, 0:48, 0:56].astype(np.float64)
    r = np.sqrt((x - 30) ** 2 + (y - 22) ** 2 + (z - 19) ** 2)
    v = np.where(r < 14, 1500 + 40 * (14 - r) + 10 * x, 0.0)
    v[4:10, :, :] += 300
    return v.astype(np.uint16)


class ModuleTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="brickray-py-")
        self.addCleanup(shutil.rmtree, self.dir, True)

    def path(self, name):
        return os.path.join(self.dir, name)

    def cli(self, *args):
        r = subprocess.run([EXE, *args], capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        return r

    def test_array_in_store_out_and_the_cli_image_byte_for_byte(self):
        vol = phantom()
        out = self.path("ph.brk")
        summary = brickray.ingest_array(vol, out, spacing=(0.8, 1.0, 1.25), origin=(-10, 5, 2))
        self.assertEqual(summary["dims"], [56, 48, 40])
        s = brickray.Store(out)
        self.assertEqual(s.shape, (40, 48, 56))
        self.assertEqual(s.dtype, np.uint16)
        np.testing.assert_array_equal(s.extract(), vol)
        # Another byte order and a non-contiguous view read the same voxels.
        big = self.path("big.brk")
        brickray.ingest_array(vol.astype(">u2")[:, ::2, :], big)
        np.testing.assert_array_equal(brickray.Store(big).extract(), vol[:, ::2, :])
        np.testing.assert_array_equal(
            s.extract(box=((3, 4, 5), (20, 30, 33))), vol[5:33, 4:30, 3:20])
        np.testing.assert_allclose(
            s.affine, [[0.8, 0, 0, -10], [0, 1, 0, 5], [0, 0, 1.25, 2], [0, 0, 0, 1]])
        self.assertEqual(s.level_shape(1), (20, 24, 28))
        counts, lo, hi = s.histogram()
        self.assertEqual(int(counts.sum()), vol.size)
        self.assertLessEqual(lo, float(vol.min()))
        self.assertGreaterEqual(hi, float(vol.max()))

        # The same scene through Python and through the CLI: identical PNG files.
        options = dict(size=(72, 60), tf="hot", shade=True, eye=(120, -80, 60), lod_bias=0.5)
        img, st = brickray.Renderer().render(s, **options)
        self.assertEqual(img.shape, (60, 72, 4))
        self.assertEqual(img.dtype, np.float32)
        self.assertTrue(st["converged"])
        self.assertGreater(float(img[..., :3].max()), 0.2)
        brickray.write_image(self.path("py.png"), img)
        self.cli("render", out, "--size", "72x60", "--tf", "hot", "--shade", "--eye",
                 "120,-80,60", "--lod-bias", "0.5", "-q", "-o", self.path("cli.png"))
        with open(self.path("py.png"), "rb") as a, open(self.path("cli.png"), "rb") as b:
            self.assertEqual(a.read(), b.read(), "the Python and CLI images differ")

    def test_renderer_keeps_its_caches_and_takes_every_render_option(self):
        out = self.path("ch2.brk")
        brickray.ingest(CH2, out, compress="zstd")
        r = brickray.Renderer()
        img, st = r.render(out, size=(64, 64), mode="mip")
        self.assertEqual(st["mode"], "mip")
        self.assertGreater(st["paging"]["bytes_read"], 0)
        img2, st2 = r.render(brickray.Store(out), size=(64, 64), mode="mip")
        np.testing.assert_array_equal(img, img2)
        # Warm: nothing read from the store again.
        self.assertEqual(st2["paging"]["bytes_read"], st["paging"]["bytes_read"])
        self.assertLessEqual(st2["frames"], st["frames"])
        # The same path ingested again holds another volume: the renderer must not reuse it.
        small = self.path("small.brk")
        cube = np.zeros((16, 16, 16), np.uint8)
        cube[4:12, 4:12, 4:12] = 1
        brickray.ingest_array(cube * 200, small)
        a, _ = r.render(small, size=(32, 32), mode="mip", window=(0, 255))
        brickray.ingest_array(cube * 50, small, force=True)
        b, _ = r.render(small, size=(32, 32), mode="mip", window=(0, 255))
        self.assertAlmostEqual(float(a[16, 16, 0]), 200 / 255, delta=0.01)
        self.assertAlmostEqual(float(b[16, 16, 0]), 50 / 255, delta=0.01)
        # Fusion with per-volume options as dicts; the CPU reference.
        pet = self.path("pet.brk")
        brickray.ingest("synthetic:pet?dims=91x109x91&spacing=2x2x2&origin=-87,-126,-70", pet)
        img3, st3 = r.render(out, pet, size=(48, 48), tf={"pet": "hot"}, weight={"pet": 0.5})
        self.assertTrue(st3["variant"].startswith("fuse2"))
        ref, sr = r.render(out, size=(48, 48), reference=True)
        self.assertEqual(sr["renderer"], "reference")
        gpu, _ = r.render(out, size=(48, 48), lod_bias=0)
        err = ref[..., :3].astype(np.float64) - gpu[..., :3]
        psnr = -10 * np.log10(max(float(np.mean(err ** 2)), 1e-12))
        self.assertGreater(psnr, 40, f"GPU against the CPU reference: {psnr:.1f} dB")
        # Shadows and AO as keywords: the CLI's lit image, and refused where the flag is.
        lit, sl = r.render(out, size=(48, 48), shade=True, shadows=True, light=(1, 0.6, 0.5),
                           ao=True)
        self.assertIn("shadows/ao", sl["variant"])
        brickray.write_image(self.path("lit_py.png"), lit)
        self.cli("render", out, "--size", "48x48", "--shade", "--shadows", "--light", "1,0.6,0.5",
                 "--ao", "-q", "-o", self.path("lit_cli.png"))
        with open(self.path("lit_py.png"), "rb") as a, open(self.path("lit_cli.png"), "rb") as b:
            self.assertEqual(a.read(), b.read(), "the lit Python and CLI images differ")
        with self.assertRaises(brickray.UsageError) as c:
            r.render(out, size=(16, 16), mode="mip", shadows=True)
        self.assertIn("shadows", str(c.exception))
        # A mesh as a keyword (a list repeats the flag): the CLI's hybrid image.
        cx, cy, cz = 30, 22, 19  # the phantom's ball (world = voxel index)
        with open(self.path("oct.obj"), "w") as f:
            for d in ((20, 0, 0), (-20, 0, 0), (0, 20, 0), (0, -20, 0), (0, 0, 20), (0, 0, -20)):
                f.write(f"v {cx + d[0]} {cy + d[1]} {cz + d[2]}\n")
            for t in ((1, 3, 5), (3, 2, 5), (2, 4, 5), (4, 1, 5), (3, 1, 6), (2, 3, 6), (4, 2, 6),
                      (1, 4, 6)):
                f.write("f %d %d %d\n" % t)
        spec = self.path("oct.obj") + "=1,0.2,0.1,0.7"
        plain, _ = r.render(out, size=(48, 48))
        hy, sh = r.render(out, size=(48, 48), mesh=[spec])
        self.assertIn("/mesh", sh["variant"])
        brickray.write_image(self.path("mesh_py.png"), hy)
        self.cli("render", out, "--size", "48x48", "--mesh", spec, "-q", "-o",
                 self.path("mesh_cli.png"))
        with open(self.path("mesh_py.png"), "rb") as a, open(self.path("mesh_cli.png"), "rb") as b:
            self.assertEqual(a.read(), b.read(), "the hybrid Python and CLI images differ")
        self.assertGreater(float(np.abs(hy - plain).max()), 0.1, "the mesh shows")
        with self.assertRaises(brickray.IoError) as c:
            r.render(out, size=(16, 16), mesh=[self.path("none.obj")])
        self.assertIn("none.obj", str(c.exception))

    def test_slices_are_the_voxels_of_their_plane(self):
        vol = phantom()
        out = self.path("s.brk")
        brickray.ingest_array(vol, out)
        img = brickray.slice(out, plane="axial", at=19, window=(0, 3000))
        self.assertEqual(img.shape, (48, 56, 4))
        # Seen from below: +x on the left, +y up; voxel (x, y, 19) at row 47 - y, column 55 - x.
        want = np.clip(vol[19, ::-1, ::-1] / 3000.0, 0, 1)
        np.testing.assert_allclose(img[..., 0], want, atol=1e-5)
        with self.assertRaises(brickray.UsageError) as c:
            brickray.slice(out, plane="diagonal")
        self.assertIn("plane", str(c.exception))

    def test_errors_are_exceptions_naming_the_problem(self):
        with self.assertRaises(brickray.IoError) as c:
            brickray.Store(self.path("none.brk"))
        self.assertIn("none.brk", str(c.exception))
        self.assertIsInstance(c.exception, OSError)
        out = self.path("v.brk")
        brickray.ingest_array(np.ones((8, 8, 8), np.float32), out)
        r = brickray.Renderer()
        with self.assertRaises(brickray.UsageError) as c:
            r.render(out, lod_bias=-1)
        self.assertIn("lod_bias", str(c.exception))
        self.assertIsInstance(c.exception, ValueError)
        with self.assertRaises(brickray.UsageError) as c:
            r.render(out, no_such_option=3)
        self.assertIn("no_such_option", str(c.exception))
        with self.assertRaises(brickray.UsageError):
            r.render(out, mode="nosuchmode")
        with self.assertRaises(brickray.UsageError) as c:
            brickray.ingest_array(np.ones((8, 8), np.uint8), self.path("flat.brk"))
        self.assertIn("3 dimensions", str(c.exception))
        with self.assertRaises(brickray.UsageError) as c:
            brickray.ingest_array(np.ones((8, 8, 8)), out)  # exists
        self.assertIn("force", str(c.exception))
        with self.assertRaises(brickray.UsageError):
            brickray.ingest_array(np.ones((8, 8, 8)), self.path("a.brk"), affine=np.zeros((4, 4)))
        with open(self.path("bad.brk"), "wb") as f:
            f.write(b"not a store at all" * 10)
        with self.assertRaises(brickray.Error) as c:
            brickray.Store(self.path("bad.brk"))
        self.assertIn("bad.brk", str(c.exception))

    def test_progress_reaches_the_callback_and_its_errors_come_back(self):
        calls = []
        brickray.ingest_array(phantom(), self.path("p.brk"),
                              progress=lambda phase, done, total: calls.append((phase, done, total)))
        self.assertTrue(calls)
        self.assertTrue(all(0 <= d <= t for _, d, t in calls))
        self.assertTrue(any(d == t and t > 0 for _, d, t in calls), calls)

        def fails(phase, done, total):
            raise KeyError("from the callback")

        with self.assertRaises(KeyError):
            brickray.ingest_array(phantom(), self.path("q.brk"), progress=fails)

    def test_the_gil_is_released_while_rendering(self):
        out = self.path("ch2.brk")
        brickray.ingest(CH2, out)
        r = brickray.Renderer()
        r.render(out, size=(32, 32))  # device and pipelines made
        count = [0]
        stop = threading.Event()

        def spin():
            while not stop.is_set():
                count[0] += 1

        t = threading.Thread(target=spin)
        t.start()
        time.sleep(0.05)
        before = count[0]
        start = time.time()
        r.render(out, size=(320, 320), reference=True)
        seconds = time.time() - start
        during = count[0] - before
        stop.set()
        t.join()
        self.assertGreater(seconds, 0.2)
        # With the GIL held the thread would not run at all during the call.
        self.assertGreater(during, 10000, f"{during} iterations in {seconds:.2f} s")


if __name__ == "__main__":
    unittest.main()
