// Replays saved fuzz inputs (tests/fuzz/regressions/<target>-*) through the targets: every
// input that once crashed a reader must now be rejected or accepted cleanly.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <vector>

#include "tests/fuzz/fuzz_targets.h"

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: fuzz_regressions DIR\n");
        return 2;
    }
    int passed = 0;
    std::vector<std::filesystem::path> files;
    for (const auto& e : std::filesystem::directory_iterator(argv[1]))
        if (e.is_regular_file()) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (const auto& p : files) {
        std::string name = p.filename().string();
        std::string target = name.substr(0, name.find('-'));
        std::ifstream f(p, std::ios::binary);
        std::vector<uint8_t> data((std::istreambuf_iterator<char>(f)), {});
        brickray::fuzz::run(brickray::fuzz::targetFromName(target), data.data(), data.size());
        ++passed;
    }
    std::printf("%d passed, 0 failed\n", passed);
    return passed > 0 ? 0 : 1;
}
