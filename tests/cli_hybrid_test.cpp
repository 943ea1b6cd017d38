// Hybrid rendering from the command line: `render --mesh` and `view --mesh` with a mesh made by
// `brickray mesh`, against the CPU reference (`render --reference`), and its bad inputs.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "ingest/file_io.h"
#include "tests/cli_support.h"

namespace brickray {
namespace {

TEST_F(Cli, AMeshInsideTheVolumeRendersAsTheReferenceDrawsIt) {
    // A ball of radius 20 voxels (1 mm) in a 64^3 volume, values falling from 1 at its centre:
    // its iso surface at 0.5 (radius 10 mm) becomes the mesh inside the semi-transparent ball.
    const int n = 64;
    std::vector<float> f(size_t(n) * n * n);
    const double c = (n - 1) / 2.0;
    for (int z = 0; z < n; ++z)
        for (int y = 0; y < n; ++y)
            for (int x = 0; x < n; ++x) {
                const double r =
                    std::sqrt((x - c) * (x - c) + (y - c) * (y - c) + (z - c) * (z - c));
                f[size_t((z * n + y) * n + x)] = float(std::max(0.0, 1 - r / 20));
            }
    writeNiftiRaw(path("ball.nii"), {n, n, n}, DT_FLOAT32, f.data(), f.size() * 4);
    const std::string store = path("ball.brk");
    ASSERT_EQ(run("ingest " + path("ball.nii") + " -o " + store + " -q").code, 0);
    const std::string mesh = path("core.obj");
    RunResult m = run("mesh " + store + " --iso 0.5 -o " + mesh + " -q");
    ASSERT_EQ(m.code, 0) << m.err;
    {
        std::ofstream tf(path("tf.json"));
        tf << R"({"points": [[0, 0, 0, 0, 0], [0.2, 0.9, 0.9, 0.9, 0.05], [1, 0.9, 0.9, 0.9, 0.05]],
                  "distance_mm": 1})";
    }
    const std::string r = "render " + store + " --size 64x64 --view anterior --tf " +
                          path("tf.json") + " -q --mesh " + mesh + "=1,0.2,0.1 -o ";
    RunResult g = run(r + path("gpu.png") + " --stats " + path("st.json"));
    ASSERT_EQ(g.code, 0) << g.err;
    ASSERT_EQ(run(r + path("ref.png") + " --reference").code, 0);
    const PngDiff d = comparePngs(path("gpu.png"), path("ref.png"));
    std::printf("gpu vs reference: max %.4f, PSNR %.1f dB\n", d.maxAbs, d.psnr);
    EXPECT_GT(d.psnr, 35);
    std::ifstream in(path("st.json"));
    const std::string js((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_NE(js.find("/mesh"), std::string::npos) << js;
    // The red core shows through the ball.
    ASSERT_EQ(run("render " + store + " --size 64x64 --view anterior --tf " + path("tf.json") +
                  " -q -o " + path("plain.png"))
                  .code,
              0);
    uint32_t w, h;
    const std::vector<float> gp = readImageRgb(path("gpu.png"), w, h);
    const std::vector<float> pp = readImageRgb(path("plain.png"), w, h);
    const size_t centre = (size_t(32) * w + 32) * 3;
    EXPECT_GT(gp[centre], gp[centre + 1] + 0.25) << "red over green";
    EXPECT_LT(std::abs(pp[centre] - pp[centre + 1]), 0.04) << "grey without it";

    // The viewer draws it too: its screenshot is the render.
    {
        std::ofstream f(path("mesh.json"));
        f << "{\"steps\": [{\"view\": \"anterior\", \"hold\": 50, \"screenshot\": \""
          << path("v.png") << "\"}]}";
    }
    RunResult v = run("view " + store + " --offscreen --size 64x64 -q --tf " + path("tf.json") +
                      " --mesh " + mesh + "=1,0.2,0.1 --script " + path("mesh.json"));
    ASSERT_EQ(v.code, 0) << v.err;
    EXPECT_LE(comparePngs(path("v.png"), path("gpu.png")).maxAbs, 2.0 / 255);

    // Bad input: one line naming the file or flag, no image.
    const std::string out = path("x.png");
    const std::string q = "render " + store + " --size 16x16 -o " + out + " ";
    expectFailure(run(q + "--mesh " + path("none.obj")), 1, "none.obj", out);
    {
        std::ofstream bad(path("bad.obj"));
        bad << "this is not a mesh\n";
    }
    expectFailure(run(q + "--mesh " + path("bad.obj")), 1, "bad.obj", out);
    expectFailure(run(q + "--mesh " + mesh + "=2,0,0"), 2, "--mesh", out);
    expectFailure(run(q + "--mesh " + mesh + "=1,0"), 2, "--mesh", out);
    expectFailure(run(q + "--mode mip --mesh " + mesh), 2, "--mesh does not apply to --mode mip",
                  out);
    expectFailure(run(q + "--mesh-layers 3"), 2, "--mesh-layers does not apply without --mesh",
                  out);
    expectFailure(run(q + "--mesh " + mesh + " --mesh-layers 9"), 2, "--mesh-layers 9", out);
}

}  // namespace
}  // namespace brickray
