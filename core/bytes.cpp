#include "core/bytes.h"

#include <sys/resource.h>
#include <unistd.h>

#include <cctype>
#include <cstdio>
#include <string>

#include "core/error.h"

namespace brickray {

uint64_t peakRssBytes() {
    struct rusage ru {};
    getrusage(RUSAGE_SELF, &ru);
    return uint64_t(ru.ru_maxrss) * 1024;
}

uint64_t physicalMemoryBytes() {
    const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
    return pages > 0 && page > 0 ? uint64_t(pages) * uint64_t(page) : (uint64_t(8) << 30);
}

uint64_t currentRssBytes() {
    FILE* f = std::fopen("/proc/self/statm", "r");
    if (!f) return 0;
    unsigned long size = 0, resident = 0;
    if (std::fscanf(f, "%lu %lu", &size, &resident) != 2) resident = 0;
    std::fclose(f);
    return uint64_t(resident) * uint64_t(sysconf(_SC_PAGESIZE));
}

uint64_t parseByteSize(const std::string& text) {
    size_t pos = 0;
    double v = 0;
    try {
        v = std::stod(text, &pos);
    } catch (...) {
        throw UsageError(fmt::format("bad size '{}' (expected e.g. 256M, 2G, 4096)", text));
    }
    std::string suffix = text.substr(pos);
    for (auto& c : suffix) c = char(std::toupper(static_cast<unsigned char>(c)));
    double mul = 1;
    if (suffix == "" || suffix == "B")
        mul = 1;
    else if (suffix == "K" || suffix == "KB" || suffix == "KIB")
        mul = 1024.0;
    else if (suffix == "M" || suffix == "MB" || suffix == "MIB")
        mul = 1024.0 * 1024;
    else if (suffix == "G" || suffix == "GB" || suffix == "GIB")
        mul = 1024.0 * 1024 * 1024;
    else if (suffix == "T" || suffix == "TB" || suffix == "TIB")
        mul = 1024.0 * 1024 * 1024 * 1024;
    else
        throw UsageError(fmt::format("bad size '{}' (unknown suffix '{}')", text, suffix));
    if (!(v >= 0) || v * mul > 1e18)
        throw UsageError(fmt::format("bad size '{}' (out of range)", text));
    return uint64_t(v * mul);
}

std::string formatBytes(double bytes) {
    const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
    int u = 0;
    while (bytes >= 1024 && u < 4) {
        bytes /= 1024;
        ++u;
    }
    return u == 0 ? fmt::format("{:.0f} {}", bytes, units[u])
                  : fmt::format("{:.1f} {}", bytes, units[u]);
}

}  // namespace brickray
