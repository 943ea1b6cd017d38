// End-to-end tests of the brickray CLI: real data round trips, bad inputs, crash safety,
// corruption detection and the memory budget.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <nifti/nifti1_io.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "core/morton.h"
#include "ingest/brick_layout.h"
#include "ingest/store_reader.h"
#include "render/image_io.h"
#include "tests/cli_support.h"

namespace brickray {
namespace {

TEST_F(Cli, Ch2RoundTripLevel0ExactLevel1MeanAndAprons) {
    ASSERT_TRUE(fs::exists(kCh2)) << "install mricron-data (tools/setup.sh)";
    Vec3i d;
    std::vector<uint8_t> orig = readNiftiU8(kCh2, d);
    ASSERT_EQ(d, (Vec3i{181, 217, 181}));
    std::string store = path("ch2.brk");
    RunResult r = run("ingest " + kCh2 + " -o " + store + " --quiet");
    ASSERT_EQ(r.code, 0) << r.err;

    // Level 0 through extract to NIfTI equals the source voxels exactly, with its affine.
    ASSERT_EQ(run("extract " + store + " --level 0 -o " + path("l0.nii")).code, 0);
    Vec3i d0;
    std::vector<uint8_t> l0 = readNiftiU8(path("l0.nii"), d0);
    EXPECT_EQ(d0, d);
    EXPECT_TRUE(l0 == orig);
    nifti_image* a = nifti_image_read(kCh2.c_str(), 0);
    nifti_image* b = nifti_image_read(path("l0.nii").c_str(), 0);
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            EXPECT_NEAR(a->sto_xyz.m[i][j], b->sto_xyz.m[i][j], 1e-4);
        }
    nifti_image_free(a);
    nifti_image_free(b);

    // Level 1 (raw) equals the documented mean of the 2x2x2 children, clamped at odd edges,
    // rounded half up.
    ASSERT_EQ(run("extract " + store + " --level 1 -o " + path("l1.raw")).code, 0);
    Vec3i d1{(d[0] + 1) / 2, (d[1] + 1) / 2, (d[2] + 1) / 2};
    std::vector<uint8_t> l1(size_t(d1[0] * d1[1] * d1[2]));
    std::ifstream(path("l1.raw"), std::ios::binary)
        .read(reinterpret_cast<char*>(l1.data()), l1.size());
    EXPECT_EQ(fs::file_size(path("l1.raw")), l1.size());
    auto at0 = [&](int64_t x, int64_t y, int64_t z) {
        x = std::min(x, d[0] - 1);
        y = std::min(y, d[1] - 1);
        z = std::min(z, d[2] - 1);
        return int(orig[size_t((z * d[1] + y) * d[0] + x)]);
    };
    size_t bad = 0;
    std::vector<uint8_t> ref1(l1.size());
    for (int64_t z = 0; z < d1[2]; ++z)
        for (int64_t y = 0; y < d1[1]; ++y)
            for (int64_t x = 0; x < d1[0]; ++x) {
                int s = 0;
                for (int c = 0; c < 8; ++c)
                    s += at0(2 * x + (c & 1), 2 * y + ((c >> 1) & 1), 2 * z + (c >> 2));
                int mean = (2 * s + 8) / 16;
                ref1[size_t((z * d1[1] + y) * d1[0] + x)] = uint8_t(mean);
                bad += l1[size_t((z * d1[1] + y) * d1[0] + x)] != mean;
            }
    EXPECT_EQ(bad, 0u);

    // A sub-box of level 0.
    ASSERT_EQ(
        run("extract " + store + " --level 0 --box 30,40,50,95,101,64 -o " + path("box.raw")).code,
        0);
    std::vector<uint8_t> box(65 * 61 * 14);
    std::ifstream(path("box.raw"), std::ios::binary)
        .read(reinterpret_cast<char*>(box.data()), box.size());
    size_t n = 0, badBox = 0;
    for (int z = 50; z < 64; ++z)
        for (int y = 40; y < 101; ++y)
            for (int x = 30; x < 95; ++x) badBox += box[n++] != at0(x, y, z);
    EXPECT_EQ(badBox, 0u);

    // Every stored apron voxel equals its neighbour (or the clamped edge), levels 0 and 1.
    auto s = Store::open(store);
    const int B = s->meta().brickEdge, E = B + 2;
    std::vector<uint8_t> brick(size_t(E) * E * E);
    for (int l = 0; l < 2; ++l) {
        const Vec3i ld = s->meta().levels[size_t(l)].dims;
        auto ref = [&](int64_t x, int64_t y, int64_t z) {
            x = std::clamp<int64_t>(x, 0, ld[0] - 1);
            y = std::clamp<int64_t>(y, 0, ld[1] - 1);
            z = std::clamp<int64_t>(z, 0, ld[2] - 1);
            return l == 0 ? at0(x, y, z) : int(ref1[size_t((z * ld[1] + y) * ld[0] + x)]);
        };
        size_t badApron = 0;
        for (const BrickRecord& rec : s->records(l)) {
            s->readBrick(l, rec, brick.data());
            Vec3i c = mortonDecode(rec.morton);
            for (int z = 0; z < E; ++z)
                for (int y = 0; y < E; ++y)
                    for (int x = 0; x < E; ++x)
                        badApron += brick[size_t((z * E + y) * E + x)] !=
                                    ref(c[0] * B + x - 1, c[1] * B + y - 1, c[2] * B + z - 1);
        }
        EXPECT_EQ(badApron, 0u) << "level " << l;
    }
    EXPECT_EQ(run("verify " + store).code, 0);
    RunResult info = run("info --json " + store);
    ASSERT_EQ(info.code, 0);
    auto j = nlohmann::json::parse(info.out);
    EXPECT_EQ(j["dims"], nlohmann::json({181, 217, 181}));
    EXPECT_EQ(j["dtype"], "uint8");
    uint64_t histTotal = 0;
    for (auto c : j["histogram"]["counts"]) histTotal += c.get<uint64_t>();
    EXPECT_EQ(histTotal, orig.size());
    EXPECT_EQ(j["value_range"][0], double(*std::min_element(orig.begin(), orig.end())));
    EXPECT_EQ(j["value_range"][1], double(*std::max_element(orig.begin(), orig.end())));
    EXPECT_EQ(j["source"]["bytes"], fs::file_size(kCh2));
}

TEST_F(Cli, DefaultCodecIsBloscForWideVoxelsAndLz4ForBytes) {
    // 16-bit voxels: Blosc (byte shuffle + LZ4) without --compress, smaller than plain LZ4,
    // and level 0 reads back exactly.
    const std::string raw = path("ml.raw");
    ASSERT_EQ(
        run("generate 'synthetic:marschner-lobb?dims=70x61x53&dtype=uint16' -o " + raw + " -q")
            .code,
        0);
    const std::string flags = " --dims 70,61,53 --dtype uint16 -q";
    ASSERT_EQ(run("ingest " + raw + " -o " + path("auto.brk") + flags).code, 0);
    ASSERT_EQ(run("ingest " + raw + " -o " + path("lz4.brk") + flags + " --compress lz4").code, 0);
    {
        auto s = Store::open(path("auto.brk"));
        EXPECT_EQ(s->meta().compression, "blosc");
        size_t blosc = 0;
        for (int l = 0; l < s->meta().levelCount(); ++l)
            for (const BrickRecord& r : s->records(l)) blosc += r.codec == uint8_t(Codec::Blosc);
        EXPECT_GT(blosc, 0u);
        EXPECT_LT(fs::file_size(path("auto.brk")), fs::file_size(path("lz4.brk")));
    }
    ASSERT_EQ(run("extract " + path("auto.brk") + " --level 0 -o " + path("l0.raw")).code, 0);
    std::ifstream a(raw, std::ios::binary), b(path("l0.raw"), std::ios::binary);
    std::string va((std::istreambuf_iterator<char>(a)), {}),
        vb((std::istreambuf_iterator<char>(b)), {});
    EXPECT_EQ(va.size(), size_t(70 * 61 * 53 * 2));
    EXPECT_TRUE(va == vb);
    EXPECT_EQ(run("verify " + path("auto.brk")).code, 0);
    // 8-bit voxels: plain LZ4 (a shuffle of 1-byte voxels changes nothing).
    ASSERT_EQ(run("ingest " + kCh2 + " -o " + path("ch2.brk") + " -q").code, 0);
    EXPECT_EQ(Store::open(path("ch2.brk"))->meta().compression, "lz4");
    expectFailure(run("ingest " + kCh2 + " -o " + path("x.brk") + " --compress lzma"), 2, "blosc");
}

TEST_F(Cli, VerifyNamesTheBrickWithAFlippedByte) {
    std::string store = path("ch2.brk");
    ASSERT_EQ(run("ingest " + kCh2 + " -o " + store + " -q").code, 0);
    auto s = Store::open(store);
    // Flip one byte inside the 5th stored brick of level 0.
    const BrickRecord rec = s->records(0)[4];
    Vec3i c = mortonDecode(rec.morton);
    s.reset();
    {
        std::fstream f(store, std::ios::in | std::ios::out | std::ios::binary);
        f.seekg(std::streamoff(rec.offset + rec.size / 2));
        char byte;
        f.read(&byte, 1);
        byte ^= 0x10;
        f.seekp(std::streamoff(rec.offset + rec.size / 2));
        f.write(&byte, 1);
    }
    RunResult r = run("verify " + store);
    EXPECT_EQ(r.code, 1);
    std::string name =
        fmt::format("brick (level 0, {},{},{}, morton {:#x})", c[0], c[1], c[2], rec.morton);
    EXPECT_NE(r.err.find(name), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("checksum mismatch"), std::string::npos) << r.err;
    // Extract of the damaged brick fails naming it, rather than returning bad voxels.
    RunResult e = run("extract " + store + " --level 0 -o " + path("x.raw"));
    EXPECT_EQ(e.code, 1);
    EXPECT_NE(e.err.find("checksum mismatch"), std::string::npos) << e.err;
    EXPECT_FALSE(fs::exists(path("x.raw")));

    // A flipped byte in the metadata makes the store fail to open at all.
    ASSERT_EQ(run("ingest " + kCh2 + " -o " + store + " -q --force").code, 0);
    {
        std::fstream f(store, std::ios::in | std::ios::out | std::ios::binary);
        f.seekp(100);
        f.write("#", 1);
    }
    expectFailure(run("info " + store), 1, "header checksum mismatch");
}

TEST_F(Cli, KilledIngestLeavesNothingThatOpens) {
    std::string store = path("killed.brk");
    pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
        int devnull = ::open("/dev/null", O_WRONLY);
        dup2(devnull, 2);
        execl(BRICKRAY_EXE, "brickray", "ingest", "synthetic:noise?dims=384x384x384&dtype=uint16",
              "-o", store.c_str(), "-q", static_cast<char*>(nullptr));
        _exit(127);
    }
    usleep(700 * 1000);
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFSIGNALED(status)) << "ingest finished before it could be killed";
    EXPECT_FALSE(fs::exists(store));
    // Nothing left in the folder opens as a store (with O_TMPFILE nothing is left at all).
    for (const std::string& f : listDir()) {
        EXPECT_NE(run("info " + path(f)).code, 0) << f;
    }
    EXPECT_TRUE(listDir().empty());

    // A store cut short (as by a copy interrupted mid-way) does not open either.
    ASSERT_EQ(run("ingest " + kCh2 + " -o " + store + " -q").code, 0);
    fs::resize_file(store, fs::file_size(store) / 2);
    expectFailure(run("info " + store), 1, "truncated");
    expectFailure(run("verify " + store), 1, store);
}

TEST_F(Cli, BadInputsGiveOneLineErrorsAndNoStore) {
    std::string out = path("out.brk");
    // Missing input.
    expectFailure(run("ingest " + path("nope.nii") + " -o " + out), 1, "nope.nii", out);
    // Unknown format.
    { std::ofstream(path("x.xyz")) << "hello"; }
    expectFailure(run("ingest " + path("x.xyz") + " -o " + out), 2, "x.xyz", out);

    // Truncated NIfTI: header promises more voxels than the file holds.
    std::vector<uint16_t> v(20 * 20 * 20, 7);
    writeNiftiRaw(path("t.nii"), {20, 20, 20}, DT_UINT16, v.data(), v.size() * 2);
    fs::resize_file(path("t.nii"), 352 + 5000);
    expectFailure(run("ingest " + path("t.nii") + " -o " + out), 1, "t.nii", out);

    // Truncated and corrupt gzip NIfTI.
    std::vector<uint8_t> noise(64 * 64 * 64);
    std::mt19937 rng{5};
    for (auto& x : noise) x = uint8_t(rng());
    writeNiftiRaw(path("g.nii.gz"), {64, 64, 64}, DT_UINT8, noise.data(), noise.size());
    fs::resize_file(path("g.nii.gz"), fs::file_size(path("g.nii.gz")) * 6 / 10);
    expectFailure(run("ingest " + path("g.nii.gz") + " -o " + out), 1, "g.nii.gz", out);
    writeNiftiRaw(path("c.nii.gz"), {64, 64, 64}, DT_UINT8, noise.data(), noise.size());
    {
        std::fstream f(path("c.nii.gz"), std::ios::in | std::ios::out | std::ios::binary);
        f.seekp(2000);
        std::string junk(3000, 'Z');
        f.write(junk.data(), std::streamsize(junk.size()));
    }
    expectFailure(run("ingest " + path("c.nii.gz") + " -o " + out), 1, "c.nii.gz", out);
    { std::ofstream(path("junk.nii")) << std::string(400, 'j'); }
    expectFailure(run("ingest " + path("junk.nii") + " -o " + out), 1, "junk.nii", out);

    // Unsupported types.
    std::vector<float> cplx(8 * 8 * 8 * 2, 1.f);
    writeNiftiRaw(path("cplx.nii"), {8, 8, 8}, DT_COMPLEX64, cplx.data(), cplx.size() * 4);
    expectFailure(run("ingest " + path("cplx.nii") + " -o " + out), 1, "unsupported NIfTI datatype",
                  out);
    // RGB24 voxels: a file short of its third sample per voxel, and a fourth channel.
    std::vector<uint8_t> rgb(8 * 8 * 8 * 3, 1);
    writeNiftiRaw(path("rgb.nii"), {8, 8, 8}, DT_RGB24, rgb.data(), rgb.size());
    std::filesystem::resize_file(path("rgb.nii"),
                                 std::filesystem::file_size(path("rgb.nii")) - 512);
    expectFailure(run("ingest " + path("rgb.nii") + " -o " + out), 1, "3 x uint8", out);
    writeNiftiRaw(path("rgb.nii"), {8, 8, 8}, DT_RGB24, rgb.data(), rgb.size());
    expectFailure(run("ingest " + path("rgb.nii") + " -o " + out + " --channel 3"), 2,
                  "--channel 3", out);

    // Raw whose size disagrees with --dims; zero and absurd dims.
    { std::ofstream(path("s.raw"), std::ios::binary) << std::string(1000, 'a'); }
    expectFailure(run("ingest " + path("s.raw") + " --dims 10,10,11 --dtype uint8 -o " + out), 1,
                  "s.raw", out);
    expectFailure(run("ingest " + path("s.raw") + " --dims 0,10,10 --dtype uint8 -o " + out), 1,
                  "s.raw", out);
    expectFailure(run("ingest " + path("s.raw") + " --dims 10,10,10 --dtype complex -o " + out), 2,
                  "complex", out);
    auto nrrd = [&](const std::string& name, const std::string& sizes) {
        std::ofstream f(path(name), std::ios::binary);
        f << "NRRD0004\ntype: uint8\ndimension: 3\nsizes: " << sizes << "\nencoding: raw\n\n"
          << std::string(1000, 'x');
    };
    nrrd("zero.nrrd", "0 10 10");
    expectFailure(run("ingest " + path("zero.nrrd") + " -o " + out), 1, "zero.nrrd", out);
    nrrd("huge.nrrd", "100000 100000 100000");
    expectFailure(run("ingest " + path("huge.nrrd") + " -o " + out), 1, "huge.nrrd", out);
    nrrd("wide.nrrd", "9000000 1 1");
    expectFailure(run("ingest " + path("wide.nrrd") + " -o " + out), 1, "exceed the limit", out);
    // A NIfTI header claiming absurd dims.
    {
        nifti_1_header h{};
        h.sizeof_hdr = 348;
        h.dim[0] = 3;
        h.dim[1] = h.dim[2] = h.dim[3] = 30000;
        h.datatype = DT_UINT8;
        h.bitpix = 8;
        h.vox_offset = 352;
        h.pixdim[1] = h.pixdim[2] = h.pixdim[3] = 1;
        std::memcpy(h.magic, "n+1\0", 4);
        std::ofstream f(path("absurd.nii"), std::ios::binary);
        f.write(reinterpret_cast<char*>(&h), sizeof h);
        f << std::string(4 + 100, '\0');
    }
    expectFailure(run("ingest " + path("absurd.nii") + " -o " + out), 1, "absurd.nii", out);

    // Existing output without --force is a usage error; the existing file is untouched.
    { std::ofstream(out) << "keep"; }
    RunResult r = run("ingest " + kCh2 + " -o " + out);
    EXPECT_EQ(r.code, 2);
    EXPECT_EQ(fs::file_size(out), 4u);
    fs::remove(out);
    // Bad flag values.
    expectFailure(run("ingest " + kCh2 + " -o " + out + " --memory-budget lots"), 2, "lots", out);
    expectFailure(run("ingest " + kCh2 + " -o " + out + " --brick 3"), 2, "--brick", out);
    expectFailure(run("ingest " + kCh2 + " -o " + out + " --compress zip"), 2, "zip", out);
    // Only what failed must be left over: the inputs we wrote.
    for (const std::string& f : listDir()) {
        EXPECT_EQ(f.find(".brk"), std::string::npos) << f;
    }
}

TEST_F(Cli, NonFiniteFloatsPolicyIsAppliedAndCounted) {
    const Vec3i d{16, 16, 16};
    std::vector<float> v(size_t(d[0] * d[1] * d[2]), 2.5f);
    v[10] = std::nanf("");
    v[11] = std::nanf("");
    v[300] = INFINITY;
    v[301] = -INFINITY;
    v[302] = -INFINITY;
    writeNiftiRaw(path("f.nii"), d, DT_FLOAT32, v.data(), v.size() * 4);
    std::string store = path("f.brk");
    // (Its edges are all 2.5, which would be the chosen background; NaN becomes the background.)
    RunResult r = run("ingest " + path("f.nii") + " -o " + store + " --background-value 0");
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_NE(r.err.find("2 NaN"), std::string::npos) << r.err;
    auto j = nlohmann::json::parse(run("info --json " + store).out);
    EXPECT_EQ(j["nan_count"], 2);
    EXPECT_EQ(j["inf_count"], 3);
    ASSERT_EQ(run("extract " + store + " --level 0 -o " + path("f.raw")).code, 0);
    std::vector<float> got(v.size());
    std::ifstream(path("f.raw"), std::ios::binary)
        .read(reinterpret_cast<char*>(got.data()), got.size() * 4);
    EXPECT_EQ(got[10], 0.f);
    EXPECT_EQ(got[300], std::numeric_limits<float>::max());
    EXPECT_EQ(got[301], std::numeric_limits<float>::lowest());
    EXPECT_EQ(got[12], 2.5f);
    EXPECT_EQ(run("verify " + store).code, 0);
}

TEST_F(Cli, UnwritableOrFullOutput) {
    // Output folder does not exist / is a file.
    expectFailure(run("ingest " + kCh2 + " -o " + path("no/such/dir/x.brk")), 1, "no/such/dir");
    { std::ofstream(path("afile")) << "x"; }
    expectFailure(run("ingest " + kCh2 + " -o " + path("afile/x.brk")), 1, "afile");
    // A full disk, simulated by a file-size limit of 1 MiB: the write fails, nothing is left.
    std::string out = path("full.brk");
    RunResult r = run("ingest " + kCh2 + " -o " + out, "ulimit -f 1024;");
    expectFailure(r, 1, "File too large", out);
    for (const std::string& f : listDir()) {
        EXPECT_EQ(f.find("full.brk"), std::string::npos) << f;
    }
    // Extract to a full disk likewise.
    std::string store = path("ok.brk");
    ASSERT_EQ(run("ingest " + kCh2 + " -o " + store + " -q").code, 0);
    expectFailure(run("extract " + store + " -o " + path("big.raw"), "ulimit -f 1024;"), 1,
                  "big.raw", path("big.raw"));
    expectFailure(run("extract " + store + " -o " + path("big.nii"), "ulimit -f 1024;"), 1,
                  "big.nii", path("big.nii"));
}

TEST_F(Cli, PeakMemoryFollowsTheBudget) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
    GTEST_SKIP() << "sanitizer shadow memory distorts RSS";
#endif
    // 384^3 uint16 is 108 MiB dense; with a 32 MiB budget the builder's working set must stay
    // near the budget. The baseline (libraries, thread stacks) is measured on a tiny volume.
    double base = ingestPeakRssMiB("'synthetic:marschner-lobb?dims=16x16x16&dtype=uint16'", "32M");
    double big =
        ingestPeakRssMiB("'synthetic:marschner-lobb?dims=384x384x384&dtype=uint16'", "32M");
    EXPECT_LT(big - base, 32 + 24) << "baseline " << base << " MiB, 384^3: " << big << " MiB";
}

TEST_F(Cli, ZarrLargerThanTheBudgetIngestsWithinIt) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
    GTEST_SKIP() << "sanitizer shadow memory distorts RSS";
#endif
    // A 384^3 uint16 OME-Zarr (108 MiB of voxels) ingested with a 32 MiB budget.
    std::string zarr = path("ml.zarr");
    ASSERT_EQ(
        run("generate 'synthetic:marschner-lobb?dims=384x384x384&dtype=uint16' -o " + zarr + " -q")
            .code,
        0);
    ASSERT_EQ(run("generate 'synthetic:marschner-lobb?dims=16x16x16&dtype=uint16' -o " +
                  path("tiny.zarr") + " -q")
                  .code,
              0);
    double base = ingestPeakRssMiB(path("tiny.zarr"), "32M");
    double big = ingestPeakRssMiB(zarr, "32M");
    EXPECT_LT(big - base, 32 + 24) << "baseline " << base << " MiB, 384^3 Zarr: " << big << " MiB";
    // And the store's level 0 equals the generator's voxels.
    ASSERT_EQ(run("extract " + path("m.brk") + " --level 0 --box 100,50,200,160,90,230 -o " +
                  path("a.raw"))
                  .code,
              0);
    ASSERT_EQ(run("ingest 'synthetic:marschner-lobb?dims=384x384x384&dtype=uint16' -o " +
                  path("s.brk") + " -q --memory-budget 32M")
                  .code,
              0);
    ASSERT_EQ(run("extract " + path("s.brk") + " --level 0 --box 100,50,200,160,90,230 -o " +
                  path("b.raw"))
                  .code,
              0);
    std::ifstream a(path("a.raw"), std::ios::binary), b(path("b.raw"), std::ios::binary);
    std::string sa((std::istreambuf_iterator<char>(a)), {}),
        sb((std::istreambuf_iterator<char>(b)), {});
    EXPECT_EQ(sa.size(), 60u * 40 * 30 * 2);
    EXPECT_TRUE(sa == sb);
}

TEST_F(Cli, ASparseVolumeShowsItsBlobsFromTheFirstFrame) {
    // 60 small blobs (radius 3..10 voxels) in 1024^3 at 256^2: a pixel spans about 8 voxels at
    // the default camera, so frames are drawn from levels 2-3, where a mean pyramid averages
    // most blobs away. `--downsample auto` takes the max for a volume this sparse: the first
    // frame (the discovery's loads, one full frame, nothing more) already shows the pixels the
    // converged image shows, and no fewer blobs than a mean pyramid would.
    const std::string src = "'synthetic:blobs?dims=1024x1024x1024&count=60&radius=10'";
    RunResult in = run("ingest " + src + " -o " + path("sparse.brk") + " --json -q");
    ASSERT_EQ(in.code, 0) << in.err;
    ASSERT_EQ(run("ingest " + src + " -o " + path("mean.brk") + " --downsample mean -q").code, 0);
    EXPECT_NE(in.out.find("sparse"), std::string::npos) << "the summary says why";
    auto lit = [&](const std::string& png) {
        uint32_t w = 0, h = 0;
        int n = 0;
        const std::vector<float> px = readImageChannels(png, w, h, n);
        std::vector<bool> on(size_t(w) * h);
        for (size_t i = 0; i < on.size(); ++i)
            on[i] = std::max({px[i * n], px[i * n + 1], px[i * n + 2]}) > 2.0f / 255;
        return on;
    };
    auto count = [](const std::vector<bool>& v) { return std::count(v.begin(), v.end(), true); };
    for (const std::string mode : {"dvr", "mip"}) {
        const std::string common = " --mode " + mode + " --size 256x256 -q";
        RunResult f = run("render " + path("sparse.brk") + " -o " + path("first.png") + common +
                          " --max-frames 1 --stats -");
        ASSERT_EQ(f.code, 0) << f.err;
        RunResult c =
            run("render " + path("sparse.brk") + " -o " + path("conv.png") + common + " --stats -");
        ASSERT_EQ(c.code, 0) << c.err;
        ASSERT_EQ(run("render " + path("mean.brk") + " -o " + path("mean.png") + common).code, 0);
        auto cs = nlohmann::json::parse(c.out);
        EXPECT_TRUE(cs["converged"].get<bool>());
        const std::vector<bool> a = lit(path("first.png")), b = lit(path("conv.png")),
                                m = lit(path("mean.png"));
        ASSERT_EQ(a.size(), b.size());
        long both = 0, either = 0;
        for (size_t i = 0; i < a.size(); ++i) both += a[i] && b[i], either += a[i] || b[i];
        std::printf(
            "%s: lit pixels first frame %ld, converged %ld (%ld in both, %ld in either), mean "
            "pyramid %ld; %d frames to converge, %llu bytes read\n",
            mode.c_str(), long(count(a)), long(count(b)), both, either, long(count(m)),
            cs["frames"].get<int>(),
            (unsigned long long)cs["paging"]["bytes_read"].get<uint64_t>());
        EXPECT_GT(count(b), 150) << "the blobs must show";
        EXPECT_LE(either - both, 0.05 * either) << "first frame and converged image disagree";
        EXPECT_LT(count(m), 0.8 * count(b)) << "the mean pyramid should lose blobs here";
    }
}

TEST_F(Cli, AGeneratedSparseLevelSetKeepsTheMeanAndShowsItsSpheres) {
    // `generate … -o X.vdb` writes OpenVDB level-set spheres; ingest keeps the mean for a level
    // set however sparse (11 of 720 bricks here; a max would move the surface), and render
    // draws the zero surface.
    const std::string vdb = path("spheres.vdb");
    RunResult g =
        run("generate 'synthetic:spheres?dims=320x288x256&count=4&radius=12' -o " + vdb + " -q");
    ASSERT_EQ(g.code, 0) << g.err;
    ASSERT_EQ(run("ingest " + vdb + " -o " + path("ls.brk") + " -q").code, 0);
    RunResult info = run("info " + path("ls.brk") + " --json");
    ASSERT_EQ(info.code, 0) << info.err;
    auto m = nlohmann::json::parse(info.out);
    EXPECT_EQ(m["grid_class"], "level_set");
    EXPECT_EQ(m["downsample"], "mean");
    EXPECT_NEAR(m["dims"][0].get<double>(), 320, 3);
    EXPECT_NEAR(m["dims"][2].get<double>(), 256, 3);
    RunResult r =
        run("render " + path("ls.brk") + " -o " + path("ls.png") + " --size 128x128 -q --stats -");
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_EQ(nlohmann::json::parse(r.out)["mode"], "iso");
    uint32_t w = 0, h = 0;
    int n = 0;
    const std::vector<float> px = readImageChannels(path("ls.png"), w, h, n);
    int lit = 0;
    for (size_t i = 0; i < size_t(w) * h; ++i) lit += px[i * n] > 0.1f;
    EXPECT_GT(lit, 30) << "the spheres must show";
    expectFailure(run("generate 'synthetic:spheres?dims=64x64x64&radius=40' -o " + path("big.vdb")),
                  2, "does not fit", path("big.vdb"));
    expectFailure(run("generate synthetic:blobs -o " + path("b.vdb")), 2, "level set",
                  path("b.vdb"));
}

TEST_F(Cli, RenderWritesImagesMatchingTheReference) {
    const std::string store = ingestCh2();
    ASSERT_FALSE(store.empty());
    const std::string common = " --size 64x48 --lod-bias 0 --shade -q";
    RunResult g = run("render " + store + " -o " + path("gpu.png") + common + " --stats -");
    ASSERT_EQ(g.code, 0) << g.err;
    auto st = nlohmann::json::parse(g.out);
    EXPECT_EQ(st["variant"], "dvr/post/shade");
    EXPECT_EQ(st["renderer"], "gpu");
    EXPECT_TRUE(st["converged"].get<bool>());
    EXPECT_GT(st["bricks_used_last_frame_per_level"][0].get<int>(), 0);
    RunResult r = run("render " + store + " -o " + path("ref.png") + common + " --reference");
    ASSERT_EQ(r.code, 0) << r.err;
    const PngDiff d = comparePngs(path("gpu.png"), path("ref.png"));
    ASSERT_EQ(d.w, 64u);
    ASSERT_EQ(d.h, 48u);
    ASSERT_EQ(d.w2, d.w);
    std::printf("ch2 GPU vs reference (8-bit PNGs): max %.1f/255, PSNR %.1f dB\n", d.maxAbs * 255,
                d.psnr);
    EXPECT_GT(d.lit, 300) << "the head must be visible";
    EXPECT_TRUE(d.maxAbs <= 2.0 / 255 || d.psnr >= 45) << "GPU vs reference";
    // 16-bit PNG and EXR (colour, alpha and depth channels).
    EXPECT_EQ(run("render " + store + " -o " + path("d.png") +
                  " --size 32x32 --mode depth "
                  "--bits 16 -q")
                  .code,
              0);
    EXPECT_EQ(run("render " + store + " -o " + path("m.exr") + " --size 32x32 --mode mip -q").code,
              0);
    EXPECT_TRUE(fs::exists(path("d.png")));
    EXPECT_TRUE(fs::exists(path("m.exr")));
    // A MIP through a TF flat from 60 (most of the brain): a PNG's rays may stop at the first
    // voxel past 60, but EXR's Z is the depth of the true maximum, as the reference finds it.
    {
        std::ofstream f(path("flat60.json"));
        f << R"({"points": [[20, 1, 1, 1, 0], [60, 1, 0.8, 0.6, 1]]})";
    }
    const std::string mip =
        " --size 32x32 --lod-bias 0 --mode mip --view left --tf " + path("flat60.json") + " -q";
    ASSERT_EQ(run("render " + store + " -o " + path("z.exr") + mip).code, 0);
    ASSERT_EQ(run("render " + store + " -o " + path("zref.exr") + mip + " --reference").code, 0);
    uint32_t w = 0, h = 0, w2 = 0, h2 = 0;
    int n = 0, n2 = 0;
    const std::vector<float> z = readImageChannels(path("z.exr"), w, h, n);
    const std::vector<float> zr = readImageChannels(path("zref.exr"), w2, h2, n2);
    ASSERT_EQ(n, 5);
    ASSERT_EQ(z.size(), zr.size());
    int hits = 0, near = 0;
    for (size_t i = 4; i < z.size(); i += 5) {
        if (zr[i] < 0) continue;
        ++hits;
        near += std::abs(z[i] - zr[i]) <= 1.5;  // mm: trilinear ties along a plateau aside
    }
    std::printf("MIP EXR depth: %d of %d hits within 1.5 mm of the reference's\n", near, hits);
    EXPECT_GT(hits, 300);
    EXPECT_GE(near, 0.95 * hits);
}

TEST_F(Cli, FusedRenderOfCh2AalAndAPetLikeVolumeMatchesTheReference) {
    const std::string ch2 = path("ch2.brk"), aal = path("aal.brk"), pet = path("pet.brk");
    ASSERT_EQ(run("ingest " + kCh2 + " -o " + ch2 + " -q").code, 0);
    ASSERT_EQ(run("ingest /usr/share/mricron/templates/aal.nii.gz -o " + aal + " -q").code, 0);
    ASSERT_EQ(run("ingest 'synthetic:pet?dims=91x109x91&spacing=2x2x2&origin=-87,-126,-70"
                  "&dtype=uint16' -o " +
                  pet + " -q")
                  .code,
              0);
    {
        std::ofstream f(path("shift.txt"));
        f << "# 2 mm right, 1 mm up\n1 0 0 2\n0 1 0 0\n0 0 1 1\n0 0 0 1\n";
    }
    const std::string scene = ch2 + " " + aal + " " + pet +
                              " --labels aal --select aal=Hippocampus_L,Precentral_R "
                              "--weight ch2=0.3 --overlay pet=mip --weight pet=0.7 "
                              "--transform pet=" +
                              path("shift.txt") + " --size 48x48 --lod-bias 0 -q";
    RunResult g = run("render " + scene + " -o " + path("gpu.png") + " --stats -");
    ASSERT_EQ(g.code, 0) << g.err;
    auto st = nlohmann::json::parse(g.out);
    EXPECT_EQ(st["variant"], "fuse2/dvr+mip/post");
    EXPECT_TRUE(st["converged"].get<bool>());
    EXPECT_LE(st["gpu_bytes"].get<uint64_t>(), st["gpu_budget_bytes"].get<uint64_t>());
    ASSERT_EQ(st["layers"].size(), 3u);
    EXPECT_EQ(st["layers"][1]["role"], "labels");
    EXPECT_EQ(st["layers"][2]["overlay"], "mip");
    RunResult r = run("render " + scene + " -o " + path("ref.png") + " --reference");
    ASSERT_EQ(r.code, 0) << r.err;
    const PngDiff d = comparePngs(path("gpu.png"), path("ref.png"));
    ASSERT_EQ(d.w, 48u);
    ASSERT_EQ(d.w2, d.w);
    std::printf("fused ch2 + aal + pet GPU vs reference: max %.1f/255, PSNR %.1f dB\n",
                d.maxAbs * 255, d.psnr);
    EXPECT_GT(d.lit, 300);
    EXPECT_TRUE(d.maxAbs <= 2.0 / 255 || d.psnr >= 45);
}

TEST_F(Cli, FusionBadInputsGiveOneLineErrors) {
    const std::string ch2 = path("ch2.brk"), pet = path("pet.brk");
    ASSERT_EQ(run("ingest " + kCh2 + " -o " + ch2 + " -q").code, 0);
    ASSERT_EQ(run("ingest 'synthetic:pet?dims=20x20x20&dtype=float32' -o " + pet + " -q").code, 0);
    const std::string out = path("x.png");
    const std::string r = "render " + ch2 + " " + pet + " -o " + out + " --size 16x16 ";
    expectFailure(run(r + "--weight nosuch=1"), 2, "nosuch", out);
    expectFailure(run(r + "--weight pet=heavy"), 2, "heavy", out);
    expectFailure(run(r + "--transform pet=" + path("none.txt")), 2, "none.txt", out);
    {
        std::ofstream f(path("short.txt"));
        f << "1 0 0 0\n0 1 0 0\n";
    }
    expectFailure(run(r + "--transform pet=" + path("short.txt")), 2, "short.txt", out);
    {
        std::ofstream f(path("flat.txt"));
        f << "1 0 0 0  0 1 0 0  0 0 0 0  0 0 0 1\n";
    }
    expectFailure(run(r + "--transform pet=" + path("flat.txt")), 2, "singular", out);
    expectFailure(run(r + "--labels pet"), 2, "integer ids", out);
    expectFailure(run(r + "--select ch2=Hippocampus_L"), 2, "not a label volume", out);
    expectFailure(run(r + "--mode drr"), 2, "--overlay", out);
    expectFailure(run(r + "--hide ch2 --hide pet"), 2, "nothing visible", out);
    expectFailure(run(r + "--overlay pet=bogus"), 2, "bogus", out);
    const std::string aal = path("aal.brk");
    ASSERT_EQ(run("ingest /usr/share/mricron/templates/aal.nii.gz -o " + aal + " -q").code, 0);
    expectFailure(run("render " + ch2 + " " + aal + " -o " + out +
                      " --size 16x16 --labels aal --select aal=Hippocampus_X"),
                  2, "Hippocampus_X", out);
    std::string many = "render";
    for (int i = 0; i < 8; ++i) many += " " + ch2;
    expectFailure(run(many + " -o " + out + " --size 16x16"), 2, "at most 7", out);
}

TEST_F(Cli, ViewRunsAScriptOffscreenAndRejectsBadScripts) {
    const std::string store = ingestCh2();
    ASSERT_FALSE(store.empty());
    {
        std::ofstream f(path("s.json"));
        f << "{\"steps\": [{\"view\": \"left\", \"hold\": 100, \"screenshot\": \"" << path("v.png")
          << "\"}, {\"eye\": [200, 200, 50], \"look_at\": [0, 0, 0], \"frames\": 4, "
             "\"mode\": \"mip\", \"hold\": 100, \"screenshot\": \""
          << path("m.png") << "\"}]}";
    }
    RunResult r = run("view " + store + " --offscreen --script " + path("s.json") +
                      " --size 48x40 --frame-stats - -q");
    ASSERT_EQ(r.code, 0) << r.err;
    auto j = nlohmann::json::parse(r.out);
    EXPECT_FALSE(j["window"].get<bool>());
    EXPECT_TRUE(j["summary"]["converged_at_end"].get<bool>());
    ASSERT_GT(j["frames"].size(), 4u);
    int moving = 0;
    for (const auto& f : j["frames"]) {
        moving += f["moving"].get<bool>();
        // Moving frames render at half the resolution per axis (then upscaled), still ones
        // at the full size.
        const auto size = f["render_size"].get<std::vector<int>>();
        const std::vector<int> want =
            f["moving"].get<bool>() ? std::vector<int>{24, 20} : std::vector<int>{48, 40};
        EXPECT_EQ(size, want);
    }
    EXPECT_EQ(moving, 4) << "the four interpolated frames render coarse";
    EXPECT_GT(j["frames"].back()["resident_bricks"].get<int>(), 0);
    // The offscreen screenshot is the headless render of the same camera.
    ASSERT_EQ(run("render " + store + " --view left --size 48x40 -o " + path("r.png") + " -q").code,
              0);
    const PngDiff d = comparePngs(path("v.png"), path("r.png"));
    ASSERT_EQ(d.w, 48u);
    ASSERT_EQ(d.h2, 40u);
    EXPECT_LE(d.maxAbs, 2.0 / 255);
    EXPECT_TRUE(fs::exists(path("m.png")));

    const std::string v = "view " + store + " --offscreen --size 16x16 --script ";
    expectFailure(run("view " + store + " --offscreen"), 2, "--script", "");
    expectFailure(run(v + path("none.json")), 2, "none.json", "");
    expectFailure(run(v + path("s.json") + " --moving-resolution 0"), 2, "--moving-resolution", "");
    auto bad = [&](const std::string& text, const std::string& needle) {
        std::ofstream(path("b.json")) << text;
        expectFailure(run(v + path("b.json")), 2, needle, "");
    };
    bad("{\"steps\": [", "not JSON");
    bad("{\"steps\": []}", "no steps");
    bad("{\"steps\": [{\"eye\": [1, 2]}]}", "[x, y, z]");
    bad("{\"steps\": [{\"zoom\": 2}]}", "zoom");
    bad("{\"steps\": [{\"hold\": -1}]}", ">= 0");
    bad("{\"steps\": [{\"mode\": \"bogus\"}]}", "bogus");
    bad("{\"steps\": [{\"hide\": [\"nosuch\"]}]}", "nosuch");
}

TEST_F(Cli, RenderBadInputsGiveOneLineErrors) {
    const std::string store = ingestCh2();
    ASSERT_FALSE(store.empty());
    const std::string out = path("x.png");
    const std::string r = "render " + store + " -o " + out + " --size 16x16 ";
    expectFailure(run(r + "--mode bogus"), 2, "bogus", out);
    expectFailure(run(r + "--tf " + path("none.json")), 2, "none.json", out);
    {
        std::ofstream f(path("bad.json"));
        f << "{\"points\": [[0, 1, 1]]}";
    }
    expectFailure(run(r + "--tf " + path("bad.json")), 2, "bad.json", out);
    {
        std::ofstream f(path("broken.json"));
        f << "{\"points\": [[0, 1, 1, 1, 0.5]";
    }
    expectFailure(run(r + "--tf " + path("broken.json")), 2, "broken.json", out);
    expectFailure(run("render " + store + " -o " + path("x.jpg")), 2, "x.jpg", path("x.jpg"));
    expectFailure(run("render " + path("missing.brk") + " -o " + out), 1, "missing.brk", out);
    expectFailure(run(r + "--clip 0,0,0,1"), 2, "--clip", out);
    expectFailure(run(r + "--clip-box 0,0,0,1,1,1 --clip 1,0,0,0"), 2, "6 clip planes", out);
    expectFailure(run(r + "--eye 1,2,3 --look-at 1,2,3"), 2, "coincide", out);
    expectFailure(run(r + "--classify 2d"), 2, "gradient", out);
    expectFailure(run(r + "--window 5,1"), 2, "--window", out);
    expectFailure(run("render " + store + " -o " + out + " --size 0x16"), 2, "--size", out);
    expectFailure(run(r + "--mode mip --classify preint"), 2, "preint", out);
}

}  // namespace
}  // namespace brickray
