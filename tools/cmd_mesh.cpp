// brickray mesh STORE --iso V [--level L] [--labels IDS] -o out.obj|out.ply: isosurfaces
// (render/mesh.h), one per label with --labels; prints their topology and measures.
#include <cstdio>
#include <sstream>

#include "commands.h"
#include "core/bytes.h"
#include "core/log.h"
#include "render/labels.h"
#include "render/mesh.h"

namespace brickray::cli {

Run addMesh(CLI::App& app) {
    struct Opts {
        std::string store, output, labels, labelList, budget;
        std::optional<double> iso;
        int level = 0;
        bool json = false;
    };
    auto o = std::make_shared<Opts>();
    app.add_option("store", o->store, "brick store (.brk)")->required();
    app.add_option("-o,--output", o->output, "out.obj (an object per surface) or out.ply")
        ->required();
    app.add_option("--iso", o->iso, "iso value in data units (inside: values above it)");
    app.add_option("--level", o->level, "pyramid level to mesh (0: finest)")->capture_default_str();
    app.add_option("--labels", o->labels,
                   "a label volume: ids or names (comma-separated) meshed one surface each");
    app.add_option("--label-list", o->labelList,
                   "the label list for names (default: the one beside the source file)");
    app.add_option("--memory-budget", o->budget,
                   "bound on the voxels one brick layer of the surface holds, e.g. 256M "
                   "(default: none; the mesh itself comes on top)");
    app.add_flag("--json", o->json, "print each surface's topology and measures as JSON");
    return [o, &app]() -> int {
        const bool labels = !o->labels.empty();
        if (labels == o->iso.has_value())
            throw UsageError(
                "give --iso V (an intensity surface) or --labels IDS (label surfaces)");
        refuseUnless(app, "--label-list", labels, "without --labels");
        auto store = Store::open(o->store);
        MeshOptions mo;
        if (!o->budget.empty()) mo.memoryBudgetBytes = parseByteSize(o->budget);
        std::vector<Mesh> meshes;
        if (labels) {
            const std::string list = o->labelList.empty()
                                         ? LabelTable::findBeside(store->meta().sourcePath)
                                         : o->labelList;
            const LabelTable table = list.empty() ? LabelTable{} : LabelTable::load(list);
            std::vector<std::string> items;
            std::stringstream ss(o->labels);
            for (std::string item; std::getline(ss, item, ',');) items.push_back(item);
            for (uint32_t id : table.resolve(items)) {
                Mesh m = extractIsosurface(*store, 0.5, o->level, id, mo);
                m.name = table.name(id);
                for (char& c : m.name)
                    if (c == ' ') c = '_';
                meshes.push_back(std::move(m));
            }
        } else {
            meshes.push_back(extractIsosurface(*store, *o->iso, o->level, std::nullopt, mo));
        }
        writeMeshes(o->output, meshes);
        nlohmann::json all = nlohmann::json::array();
        for (const Mesh& m : meshes) {
            const MeshStats s = meshStats(m);
            all.push_back({{"name", m.name},
                           {"vertices", s.vertices},
                           {"triangles", s.triangles},
                           {"boundary_edges", s.boundaryEdges},
                           {"non_manifold_edges", s.nonManifoldEdges},
                           {"euler", s.euler},
                           {"area_mm2", s.area},
                           {"volume_mm3", s.volume}});
            logInfo(
                "{}{}: {} vertices, {} triangles, {} boundary edges, Euler {}, area {:.6g} "
                "mm2, volume {:.6g} mm3",
                o->output, m.name.empty() ? "" : " " + m.name, s.vertices, s.triangles,
                s.boundaryEdges, s.euler, s.area, s.volume);
            if (s.triangles == 0)
                logWarn("'{}': no surface{} (the iso value lies outside the data at level {}?)",
                        o->store, m.name.empty() ? "" : " for " + m.name, o->level);
        }
        if (o->json) std::printf("%s\n", nlohmann::json{{"surfaces", all}}.dump(1).c_str());
        return 0;
    };
}

}  // namespace brickray::cli
