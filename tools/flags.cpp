#include "tools/flags.h"

#include <map>

namespace brickray::cli {

/// The flag that sets a library setting (SettingError::field) in subcommand `command`.
std::string flagOf(const std::string& command, const std::string& field) {
    if (command == "ingest") {
        if (field == "background") return "--background-value";
        if (field == "brickEdge") return "--brick";
        if (field == "seriesUid") return "--series";
    }
    static const std::map<std::string, std::string> kFlags = {
        {"allowUneven", "--allow-uneven"},
        {"annotate", "--annotate"},
        {"at", "--at"},
        {"bins", "--bins"},
        {"dof", "--dof"},
        {"level", "--level"},
        {"levels", "--levels"},
        {"maxVoxels", "--max-voxels"},
        {"metric", "--metric"},
        {"plane", "--plane"},
        {"channelIndex", "--channel"},
        {"timeIndex", "--time"},
        {"background", "--background"},
        {"bits", "--bits"},
        {"capPlane", "--cut-plane"},
        {"classify", "--classify"},
        {"clips", "--clip"},
        {"depthCue", "--depth-cue"},
        {"shadows", "--shadows"},
        {"ao", "--ao"},
        {"light", "--light"},
        {"aoRadiusMm", "--ao-radius"},
        {"aoStrength", "--ao-strength"},
        {"aoDirections", "--ao-directions"},
        {"lightResolution", "--light-resolution"},
        {"meshes", "--mesh"},
        {"meshLayers", "--mesh-layers"},
        {"depthOpacity", "--depth-opacity"},
        {"drrScale", "--drr-scale"},
        {"eye", "--eye"},
        {"gpuBudgetBytes", "--gpu-budget"},
        {"hostBudgetBytes", "--host-budget"},
        {"isoColor", "--iso-color"},
        {"lodBias", "--lod-bias"},
        {"lookAt", "--look-at"},
        {"midaGamma", "--gamma"},
        {"mipWeight", "--blend"},
        {"mode", "--mode"},
        {"overlay", "--overlay"},
        {"rawDims", "--dims"},
        {"rawDType", "--dtype"},
        {"select", "--select"},
        {"slab", "--slab"},
        {"stepVoxels", "--step"},
        {"up", "--up"},
        {"view", "--view"},
        {"window", "--window"}};
    auto it = kFlags.find(field);
    return it == kFlags.end() ? field : it->second;
}

/// An error's message with its hint's settings named by the command's flags.
std::string withFlags(const std::string& command, const brickray::Error& e) {
    if (e.hintFields().empty()) return e.what();
    std::vector<std::string> flags;
    for (const std::string& f : e.hintFields()) flags.push_back(flagOf(command, f));
    return brickray::Error::withHint(e.message(), flags, e.hintWhy());
}

std::string messageOf(const std::string& command, const std::exception& e) {
    if (const auto* se = dynamic_cast<const SettingError*>(&e)) {
        const std::string see =
            se->see().empty() ? "" : " (see " + flagOf(command, se->see()) + ")";
        return flagOf(command, se->field()) + se->detail() + see;
    }
    if (const auto* be = dynamic_cast<const Error*>(&e)) return withFlags(command, *be);
    return e.what();
}

}  // namespace brickray::cli
