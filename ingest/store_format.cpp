#include "store_format.h"

#include <nlohmann/json.hpp>

namespace brickray {

using nlohmann::json;

const char* codecName(Codec c) {
    switch (c) {
        case Codec::None:
            return "none";
        case Codec::Lz4:
            return "lz4";
        case Codec::Zstd:
            return "zstd";
        case Codec::Blosc:
            return "blosc";
    }
    return "?";
}

Codec parseCodec(const std::string& name) {
    if (name == "none") return Codec::None;
    if (name == "lz4") return Codec::Lz4;
    if (name == "zstd") return Codec::Zstd;
    if (name == "blosc") return Codec::Blosc;
    throw UsageError(fmt::format("unknown compression '{}' (none, lz4, zstd, blosc)", name));
}

std::string toolVersion() { return "brickray 0.1.0"; }

std::string metaToJson(const StoreMeta& m, int indent) {
    json j;
    j["format"] = "brickray-store";
    j["version"] = {m.versionMajor, m.versionMinor};
    j["dims"] = m.dims;
    j["dtype"] = dtypeName(m.dtype);
    j["affine"] = m.affine.m;
    j["background"] = m.background;
    j["value_scale"] = m.valueScale;
    j["value_offset"] = m.valueOffset;
    j["value_range"] = {m.valueMin, m.valueMax};
    j["histogram"] = {
        {"lo", m.histogram.lo}, {"hi", m.histogram.hi}, {"counts", m.histogram.counts}};
    j["brick_edge"] = m.brickEdge;
    j["apron"] = m.apron;
    j["downsample"] = m.downsample;
    j["compression"] = m.compression;
    json levels = json::array();
    for (const auto& l : m.levels)
        levels.push_back({{"dims", l.dims},
                          {"bricks", l.bricks},
                          {"record_count", l.recordCount},
                          {"index_offset", l.indexOffset},
                          {"stored_bricks", l.storedBricks},
                          {"constant_bricks", l.constantBricks},
                          {"data_offset", l.dataOffset},
                          {"data_bytes", l.dataBytes}});
    j["levels"] = levels;
    j["source"] = {{"path", m.sourcePath},
                   {"format", m.sourceFormat},
                   {"file", m.sourceFile},
                   {"bytes", m.sourceBytes},
                   {"checksum", m.sourceChecksum}};
    j["nan_count"] = m.nanCount;
    j["inf_count"] = m.infCount;
    j["notes"] = m.notes;
    if (!m.gridClass.empty()) j["grid_class"] = m.gridClass;
    if (m.channelCount > 1) {
        j["channel"] = {{"index", m.channel}, {"count", m.channelCount}};
        if (!m.channelName.empty()) j["channel"]["name"] = m.channelName;
    }
    if (m.timeCount > 1) j["time"] = {{"index", m.timePoint}, {"count", m.timeCount}};
    j["tool"] = m.toolVersion;
    j["created"] = m.created;
    return j.dump(indent);
}

StoreMeta metaFromJson(const std::string& text, const std::string& path) {
    StoreMeta m;
    try {
        json j = json::parse(text);
        if (j.at("format") != "brickray-store")
            throw FormatError(fmt::format("'{}': metadata is not a brickray store", path));
        m.versionMajor = j.at("version").at(0);
        m.versionMinor = j.at("version").at(1);
        m.dims = j.at("dims").get<Vec3i>();
        m.dtype = parseDType(j.at("dtype").get<std::string>());
        m.affine.m = j.at("affine").get<std::array<double, 16>>();
        m.background = j.at("background");
        m.valueScale = j.at("value_scale");
        m.valueOffset = j.at("value_offset");
        m.valueMin = j.at("value_range").at(0);
        m.valueMax = j.at("value_range").at(1);
        m.histogram.lo = j.at("histogram").at("lo");
        m.histogram.hi = j.at("histogram").at("hi");
        m.histogram.counts = j.at("histogram").at("counts").get<std::vector<uint64_t>>();
        m.brickEdge = j.at("brick_edge");
        m.apron = j.at("apron");
        m.downsample = j.at("downsample");
        m.compression = j.at("compression");
        for (const auto& l : j.at("levels")) {
            LevelMeta lm;
            lm.dims = l.at("dims").get<Vec3i>();
            lm.bricks = l.at("bricks").get<Vec3i>();
            lm.recordCount = l.at("record_count");
            lm.indexOffset = l.at("index_offset");
            lm.storedBricks = l.at("stored_bricks");
            lm.constantBricks = l.at("constant_bricks");
            lm.dataOffset = l.at("data_offset");
            lm.dataBytes = l.at("data_bytes");
            m.levels.push_back(lm);
        }
        const auto& s = j.at("source");
        m.sourcePath = s.at("path");
        m.sourceFormat = s.at("format");
        m.sourceFile = s.at("file");
        m.sourceBytes = s.at("bytes");
        m.sourceChecksum = s.at("checksum");
        m.nanCount = j.at("nan_count");
        m.infCount = j.at("inf_count");
        m.notes = j.at("notes").get<std::vector<std::string>>();
        m.gridClass = j.value("grid_class", std::string());
        if (j.contains("channel")) {
            m.channel = j["channel"].at("index").get<int64_t>();
            m.channelCount = j["channel"].at("count").get<int64_t>();
            m.channelName = j["channel"].value("name", std::string());
        }
        if (j.contains("time")) {
            m.timePoint = j["time"].at("index").get<int64_t>();
            m.timeCount = j["time"].at("count").get<int64_t>();
        }
        if (m.channelCount < 1 || m.channel < 0 || m.channel >= m.channelCount || m.timeCount < 1 ||
            m.timePoint < 0 || m.timePoint >= m.timeCount)
            throw FormatError(
                fmt::format("'{}': channel {} of {} or time point {} of {} is "
                            "out of range",
                            path, m.channel, m.channelCount, m.timePoint, m.timeCount));
        m.toolVersion = j.at("tool");
        m.created = j.at("created");
    } catch (const json::exception& e) {
        throw FormatError(fmt::format("'{}': bad store metadata: {}", path, e.what()));
    } catch (const UsageError& e) {
        throw FormatError(fmt::format("'{}': bad store metadata: {}", path, e.what()));
    }
    return m;
}

}  // namespace brickray
