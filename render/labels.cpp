#include "render/labels.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include "core/error.h"
#include "ingest/volume_source.h"
#include "render/tf_formats.h"

namespace brickray {

std::array<double, 3> generatedLabelColor(uint32_t id) {
    return hsvToRgb({std::fmod(double(id) * 0.618033988749895, 1.0), 0.75, 0.95});
}

namespace {

/// An integer colour component 0-255 of a label line, or nullopt.
std::optional<double> byteOf(const std::string& t) {
    char* end = nullptr;
    const long v = std::strtol(t.c_str(), &end, 10);
    if (t.empty() || *end != 0 || v < 0 || v > 255) return std::nullopt;
    return double(v) / 255.0;
}

}  // namespace

LabelTable LabelTable::load(const std::string& txtPath) {
    std::ifstream in(txtPath);
    if (!in) throw Error(fmt::format("'{}': cannot open the label list", txtPath));
    LabelTable t;
    t.source = txtPath;
    std::set<uint32_t> coloured;  // ids the file gives colours for
    std::string line;
    int lineNo = 0;
    auto bad = [&](const std::string& what) {
        return Error(fmt::format("'{}' line {}: {}", txtPath, lineNo, what));
    };
    while (std::getline(in, line)) {
        ++lineNo;
        if (!line.empty() && line.back() == '\r') line.pop_back();
        std::istringstream ls(line);
        std::string idText;
        if (!(ls >> idText) || idText[0] == '#') continue;
        char* end = nullptr;
        const unsigned long id = std::strtoul(idText.c_str(), &end, 10);
        if (*end != 0 || id > 0xffffffffu || !std::isdigit(static_cast<unsigned char>(idText[0])))
            throw bad(fmt::format("'{}' is not a label id", idText));
        Entry e{idText, generatedLabelColor(uint32_t(id))};
        const size_t quote = line.find('"');
        if (quote != std::string::npos) {
            // ITK-SNAP: id R G B A VIS MSH "name".
            std::istringstream fields(line.substr(0, quote));
            std::vector<std::string> f;
            for (std::string x; fields >> x;) f.push_back(x);
            const size_t close = line.find('"', quote + 1);
            if (f.size() != 7 || close == std::string::npos)
                throw bad("expected ITK-SNAP's 'id R G B A VIS MSH \"name\"'");
            for (int c = 0; c < 3; ++c) {
                auto v = byteOf(f[size_t(1 + c)]);
                if (!v)
                    throw bad(fmt::format("colour '{}' is not an integer 0-255", f[size_t(1 + c)]));
                e.rgb[size_t(c)] = *v;
            }
            end = nullptr;
            const double a = std::strtod(f[4].c_str(), &end);
            if (*end != 0 || !(a >= 0 && a <= 1))
                throw bad(fmt::format("opacity '{}' is not a number in [0, 1]", f[4]));
            if (f[5] != "0" && f[5] != "1")
                throw bad(fmt::format("visibility '{}' is not 0 or 1", f[5]));
            e.alpha = f[5] == "0" ? 0.0 : a;
            e.name = line.substr(quote + 1, close - quote - 1);
            if (e.name.empty()) e.name = idText;
            coloured.insert(uint32_t(id));
        } else {
            std::vector<std::string> f;
            for (std::string x; ls >> x;) f.push_back(x);
            if (!f.empty()) e.name = f[0];
            if (f.size() >= 4 && byteOf(f[1]) && byteOf(f[2]) && byteOf(f[3])) {
                // FreeSurfer: id name R G B [A], A the transparency.
                e.rgb = {*byteOf(f[1]), *byteOf(f[2]), *byteOf(f[3])};
                if (f.size() >= 5) {
                    auto tr = byteOf(f[4]);
                    if (!tr)
                        throw bad(fmt::format("transparency '{}' is not an integer 0-255", f[4]));
                    e.alpha = 1 - *tr;
                }
                coloured.insert(uint32_t(id));
            }
        }
        t.labels[uint32_t(id)] = e;
    }
    if (t.labels.empty()) throw Error(fmt::format("'{}': no labels in the file", txtPath));
    // The palette beside it: X.txt -> X.lut, for the ids the list gives no colour.
    std::filesystem::path lut = std::filesystem::path(txtPath).replace_extension(".lut");
    std::ifstream pl(lut, std::ios::binary);
    if (pl && coloured.size() < t.labels.size()) {
        std::vector<unsigned char> rgb(768);
        if (pl.read(reinterpret_cast<char*>(rgb.data()), 768) && pl.gcount() == 768) {
            for (auto& [id, e] : t.labels)
                if (id < 256 && !coloured.count(id))
                    e.rgb = {rgb[id] / 255.0, rgb[256 + id] / 255.0, rgb[512 + id] / 255.0};
        }
    }
    return t;
}

std::string LabelTable::findBeside(const std::string& volumePath) {
    return labelListBeside(volumePath);
}

LabelTable LabelTable::generated(uint32_t maxId) {
    LabelTable t;
    for (uint32_t id = 1; id <= maxId; ++id)
        t.labels[id] = {std::to_string(id), generatedLabelColor(id)};
    return t;
}

namespace {
std::string lower(std::string s) {
    for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}
}  // namespace

std::set<uint32_t> LabelTable::resolve(const std::vector<std::string>& items) const {
    std::set<uint32_t> ids;
    for (const std::string& item : items) {
        if (item.empty()) continue;
        char* end = nullptr;
        const unsigned long id = std::strtoul(item.c_str(), &end, 10);
        if (*end == 0 && std::isdigit(static_cast<unsigned char>(item[0]))) {
            // (An empty table knows no ids to check against: any id may be in the volume.)
            if (!labels.empty() && !labels.count(uint32_t(id)))
                throw SettingError("select",
                                   fmt::format(": no label with id {}{} (ids {}..{})", item,
                                               source.empty() ? "" : " in '" + source + "'",
                                               labels.begin()->first, labels.rbegin()->first));
            ids.insert(uint32_t(id));
            continue;
        }
        bool found = false;
        for (const auto& [i, e] : labels)
            if (e.name == item) ids.insert(i), found = true;
        if (!found)
            for (const auto& [i, e] : labels)
                if (lower(e.name) == lower(item)) ids.insert(i), found = true;
        if (!found) {
            std::string some;
            int n = 0;
            for (const auto& [i, e] : labels) {
                if (n++ == 6) break;
                some += (some.empty() ? "" : ", ") + e.name;
            }
            throw SettingError("select",
                               fmt::format(": no label named '{}'{}{}", item,
                                           source.empty() ? "" : " in '" + source + "'",
                                           some.empty() ? "" : " (labels: " + some + ", ...)"));
        }
    }
    return ids;
}

std::array<double, 3> LabelTable::color(uint32_t id) const {
    auto it = labels.find(id);
    return it != labels.end() ? it->second.rgb : generatedLabelColor(id);
}

double LabelTable::opacity(uint32_t id) const {
    auto it = labels.find(id);
    return it != labels.end() ? it->second.alpha : 1.0;
}

std::string LabelTable::name(uint32_t id) const {
    auto it = labels.find(id);
    return it != labels.end() ? it->second.name : std::to_string(id);
}

}  // namespace brickray
