#pragma once
// Shared support of the CLI tests: running the brickray executable, comparing PNGs, a fixture
// with a scratch folder per test and the one-line-error check, and small input writers.
#include <gtest/gtest.h>
#include <nifti/nifti1_io.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "ingest/types.h"
#include "render/image_io.h"

namespace brickray {

namespace fs = std::filesystem;

inline namespace cli_support {

struct RunResult {
    int code;
    std::string out, err;
};

/// Runs "brickray ARGS" through the shell (ARGS may hold redirections or a prefix like
/// "ulimit -f 64;"); returns the exit code and captured output.
inline RunResult run(const std::string& args, const std::string& prefix = "") {
    static int counter = 0;
    std::string base =
        testing::TempDir() + "/run-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
    std::string cmd =
        prefix + " '" BRICKRAY_EXE "' " + args + " >" + base + ".out 2>" + base + ".err";
    int status = std::system(("bash -c \"" + cmd + "\"").c_str());
    RunResult r;
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    auto slurp = [](const std::string& p) {
        std::ifstream f(p);
        std::stringstream ss;
        ss << f.rdbuf();
        return ss.str();
    };
    r.out = slurp(base + ".out");
    r.err = slurp(base + ".err");
    std::remove((base + ".out").c_str());
    std::remove((base + ".err").c_str());
    return r;
}

/// Two PNGs compared channel by channel (RGB in [0, 1]): sizes, the largest difference, PSNR,
/// and how many channels of the second exceed 0.1 ("lit").
struct PngDiff {
    uint32_t w = 0, h = 0, w2 = 0, h2 = 0;
    double maxAbs = 0, psnr = 0, lit = 0;
};
inline PngDiff comparePngs(const std::string& a, const std::string& ref) {
    PngDiff d;
    std::vector<float> x = readImageRgb(a, d.w, d.h);
    std::vector<float> y = readImageRgb(ref, d.w2, d.h2);
    double se = 0;
    for (size_t i = 0; i < x.size() && i < y.size(); ++i) {
        d.maxAbs = std::max(d.maxAbs, double(std::abs(x[i] - y[i])));
        se += double(x[i] - y[i]) * (x[i] - y[i]);
        d.lit += y[i] > 0.1f;
    }
    d.psnr = 10 * std::log10(double(x.size()) / std::max(se, 1e-30));
    return d;
}

inline const std::string kCh2 = BRICKRAY_TEMPLATES "/ch2.nii.gz";

class Cli : public testing::Test {
  protected:
    void SetUp() override {
        mDir = testing::TempDir() + "/cli-" + std::to_string(::getpid()) + "-" +
               testing::UnitTest::GetInstance()->current_test_info()->name();
        fs::remove_all(mDir);
        fs::create_directories(mDir);
    }
    void TearDown() override {
        if (!HasFailure()) fs::remove_all(mDir);
    }
    std::string path(const std::string& name) const { return mDir + "/" + name; }
    /// Peak RSS (MiB) of `ingest INPUT` (INPUT as the shell should see it) under a budget.
    double ingestPeakRssMiB(const std::string& input, const std::string& budget) {
        RunResult r = run("ingest " + input + " -o " + path("m.brk") +
                          " --force --json -q --memory-budget " + budget);
        EXPECT_EQ(r.code, 0) << r.err;
        return nlohmann::json::parse(r.out)["peak_rss_bytes"].get<double>() / (1 << 20);
    }
    /// Colin27 ingested into this test's folder as ch2.brk: its path ("" if ingest failed,
    /// which is reported).
    std::string ingestCh2() {
        const std::string store = path("ch2.brk");
        RunResult r = run("ingest " + kCh2 + " -o " + store + " -q");
        EXPECT_EQ(r.code, 0) << r.err;
        return r.code == 0 ? store : "";
    }
    std::vector<std::string> listDir() const {
        std::vector<std::string> v;
        for (const auto& e : fs::directory_iterator(mDir))
            v.push_back(e.path().filename().string());
        std::sort(v.begin(), v.end());
        return v;
    }
    /// Expects a failure with the given exit code, one line on stderr naming `names`, and no
    /// file at out.
    void expectFailure(const RunResult& r, int code, const std::string& names,
                       const std::string& out = "") {
        EXPECT_EQ(r.code, code) << r.err;
        // The error is the last line of stderr, starts with "brickray:" and names the input.
        std::string err = r.err;
        while (!err.empty() && err.back() == '\n') err.pop_back();
        std::string lastLine =
            err.substr(err.rfind('\n') == std::string::npos ? 0 : err.rfind('\n') + 1);
        EXPECT_EQ(lastLine.rfind("brickray: ", 0), 0u) << "stderr: " << r.err;
        EXPECT_NE(lastLine.find(names), std::string::npos) << "stderr: " << r.err;
        // Nothing but our own informational lines precede it (no library chatter).
        std::istringstream lines(err);
        for (std::string line; std::getline(lines, line);)
            EXPECT_TRUE(line.rfind("brickray: ", 0) == 0 || line.rfind("ingest '", 0) == 0 ||
                        line.rfind("warning: ", 0) == 0)
                << "unexpected stderr line: " << line;
        if (!out.empty()) {
            EXPECT_FALSE(fs::exists(out)) << out;
        }
    }
    std::string mDir;
};

inline std::vector<uint8_t> readNiftiU8(const std::string& p, Vec3i& dims) {
    nifti_image* nim = nifti_image_read(p.c_str(), 1);
    if (!nim) return {};
    dims = {nim->nx, nim->ny, nim->nz};
    std::vector<uint8_t> v(static_cast<uint8_t*>(nim->data),
                           static_cast<uint8_t*>(nim->data) + nim->nvox);
    nifti_image_free(nim);
    return v;
}

inline void writeNiftiRaw(const std::string& p, const Vec3i& d, int dt, const void* data,
                          size_t bytes) {
    int dims[8] = {3, int(d[0]), int(d[1]), int(d[2]), 1, 1, 1, 1};
    nifti_image* nim = nifti_make_new_nim(dims, dt, 0);
    nim->data = const_cast<void*>(data);
    nifti_set_filenames(nim, p.c_str(), 0, 1);
    nifti_image_write(nim);
    nim->data = nullptr;
    nifti_image_free(nim);
    (void)bytes;
}

}  // namespace cli_support
}  // namespace brickray
