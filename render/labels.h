#pragma once
/// Label volumes: a table of label ids with names, colours and opacities, and the selection of
/// labels by name or id. Ids are voxel values; label 0 is the background and never drawn unless
/// selected. Label lists are read in the forms of the tools that make atlases, line by line:
/// - MRIcron: `id name [code]`, colours from the `.lut` palette beside it (256 reds, 256
///   greens, 256 blues) or generated;
/// - FreeSurfer (`FreeSurferColorLUT.txt`): `id name R G B [A]`, 0-255, A the transparency
///   (0: opaque);
/// - ITK-SNAP (`.label`): `id R G B A VIS MSH "name"`, A the opacity in [0, 1], VIS 0 hides.
#include <array>
#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <vector>

namespace brickray {

struct LabelTable {
    struct Entry {
        std::string name;
        std::array<double, 3> rgb{1, 1, 1};
        double alpha = 1;  ///< the table's opacity of the label (scales the layer's)
        bool operator==(const Entry&) const = default;
    };
    std::map<uint32_t, Entry> labels;
    std::string source;  ///< the .txt read, or "" (ids only)
    bool operator==(const LabelTable&) const = default;

    /// Reads a label list (and the .lut beside it when there is one); errors name the file
    /// and line.
    static LabelTable load(const std::string& txtPath);
    /// The label list beside a volume file (`X.nii.gz` -> `X.nii.txt`, `X.txt`), or "".
    static std::string findBeside(const std::string& volumePath);
    /// Ids 1..maxId with generated names ("1", ...) and distinct colours.
    static LabelTable generated(uint32_t maxId);

    /// Ids for selection items, each an id or a name (exact, then case-insensitive); an
    /// unknown name is a UsageError listing a few known ones.
    std::set<uint32_t> resolve(const std::vector<std::string>& items) const;
    /// The colour of an id: the table's, else a generated one.
    std::array<double, 3> color(uint32_t id) const;
    /// The table's opacity of an id (1 when it gives none).
    double opacity(uint32_t id) const;
    std::string name(uint32_t id) const;
};

/// A distinct colour for id (golden-ratio hues), for ids without a palette entry.
std::array<double, 3> generatedLabelColor(uint32_t id);

}  // namespace brickray
