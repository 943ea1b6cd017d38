#include "vdb_writer.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/Composite.h>
#include <openvdb/tools/LevelSetSphere.h>
#include <unistd.h>

#include <cstdio>
#include <map>
#include <random>

#include "core/error.h"

namespace brickray {

void writeLevelSetSpheres(const std::string& spec, const std::string& path) {
    const std::string prefix = "synthetic:spheres";
    if (spec.rfind(prefix, 0) != 0 || (spec.size() > prefix.size() && spec[prefix.size()] != '?'))
        throw UsageError(fmt::format(
            "'{}': a .vdb output is a level set: give synthetic:spheres?dims=XxYxZ&count=N&"
            "radius=R&seed=S",
            spec));
    std::map<std::string, std::string> kv;
    if (spec.size() > prefix.size()) {
        std::string q = spec.substr(prefix.size() + 1);
        size_t at = 0;
        while (at <= q.size()) {
            size_t amp = q.find('&', at);
            const std::string item = q.substr(at, amp == std::string::npos ? amp : amp - at);
            const size_t eq = item.find('=');
            if (eq == std::string::npos || eq == 0)
                throw UsageError(fmt::format("'{}': '{}' is not KEY=VALUE", spec, item));
            kv[item.substr(0, eq)] = item.substr(eq + 1);
            if (amp == std::string::npos) break;
            at = amp + 1;
        }
    }
    auto number = [&](const std::string& key, double def) {
        auto it = kv.find(key);
        if (it == kv.end()) return def;
        char* end = nullptr;
        const double v = std::strtod(it->second.c_str(), &end);
        if (end == it->second.c_str() || *end != '\0' || !(v > 0))
            throw UsageError(
                fmt::format("'{}': {}={} must be a positive number", spec, key, it->second));
        return v;
    };
    for (const auto& [key, value] : kv)
        if (key != "dims" && key != "count" && key != "radius" && key != "seed")
            throw UsageError(
                fmt::format("'{}': unknown key '{}' (dims, count, radius, seed)", spec, key));
    double dims[3] = {256, 256, 256};
    if (auto it = kv.find("dims"); it != kv.end()) {
        long x = 0, y = 0, z = 0;
        char tail = 0;
        if (std::sscanf(it->second.c_str(), "%ldx%ldx%ld%c", &x, &y, &z, &tail) != 3 || x <= 0 ||
            y <= 0 || z <= 0)
            throw UsageError(fmt::format("'{}': dims={} is not XxYxZ", spec, it->second));
        dims[0] = double(x), dims[1] = double(y), dims[2] = double(z);
    }
    const int count = int(number("count", 16));
    const double rmax = number("radius", 48);
    const double halfBand = 3;
    for (double d : dims)
        if (d < 2 * (rmax + halfBand) + 1)
            throw UsageError(
                fmt::format("'{}': radius={} does not fit dims of {} voxels", spec, rmax, d));
    std::mt19937_64 rng(uint64_t(number("seed", 1)));
    std::uniform_real_distribution<double> u(0, 1);
    openvdb::initialize();
    openvdb::FloatGrid::Ptr grid;
    for (int i = 0; i < count; ++i) {
        const double r = i < 2 ? rmax : rmax / 4 + u(rng) * rmax * 3 / 4;
        openvdb::Vec3f c;
        for (int a = 0; a < 3; ++a) {
            const double lo = r + halfBand, hi = dims[a] - 1 - r - halfBand;
            c[a] = float(i == 0 ? lo : i == 1 ? hi : lo + u(rng) * (hi - lo));
        }
        auto s = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(float(r), c, 1.0f,
                                                                          float(halfBand));
        if (!grid)
            grid = s;
        else
            openvdb::tools::csgUnion(*grid, *s);
    }
    grid->setName("spheres");
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    const std::string tmp = path + ".partial-" + std::to_string(::getpid());
    try {
        openvdb::io::File(tmp).write({grid});
    } catch (const openvdb::Exception& e) {
        std::remove(tmp.c_str());
        throw IoError(fmt::format("write '{}': {}", path, e.what()));
    }
    if (std::rename(tmp.c_str(), path.c_str()) != 0) {
        std::remove(tmp.c_str());
        throw IoError(fmt::format("write '{}': cannot rename the temporary file", path));
    }
}

}  // namespace brickray
