// brickray tf: a transfer function (a preset placed by a store's histogram, our JSON, a
// ParaView preset or a Slicer .vp) written out as our JSON or as a ParaView preset.
#include <cstdio>
#include <fstream>
#include <memory>

#include "core/error.h"
#include "ingest/store_reader.h"
#include "render/tf_formats.h"
#include "render/transfer_function.h"
#include "tools/commands.h"

namespace brickray::cli {

Run addTf(CLI::App& app) {
    struct Opts {
        std::string store, tf, out = "-", format = "brickray";
    };
    auto o = std::make_shared<Opts>();
    app.add_option("store", o->store,
                   "brick store whose histogram places a preset's ramps (presets need one)");
    app.add_option(
           "--tf", o->tf,
           "a preset (" +
               [] {
                   std::string l;
                   for (const auto& p : transferFunctionPresets()) l += (l.empty() ? "" : ", ") + p;
                   return l;
               }() +
               "), our TF JSON, a ParaView preset JSON (FILE#NAME picks one) or a Slicer .vp")
        ->required();
    app.add_option("-o,--output", o->out, "output file, or - for stdout")->capture_default_str();
    app.add_option("--format", o->format,
                   "brickray (our TF JSON) or paraview (a colour-map preset)")
        ->check(CLI::IsMember({"brickray", "paraview"}))
        ->capture_default_str();
    return [o]() -> int {
        std::unique_ptr<Store> store;
        StoreMeta meta;
        if (!o->store.empty()) {
            store = Store::open(o->store);
            meta = store->meta();
        } else {
            for (const auto& p : transferFunctionPresets())
                if (p == o->tf && p.rfind("ct-", 0) != 0)
                    throw UsageError(fmt::format(
                        "--tf {}: this preset places its ramps by a store's histogram: give the "
                        "store",
                        p));
        }
        const TransferFunction tf = loadTransferFunction(o->tf, meta);
        const std::string text =
            o->format == "paraview" ? transferFunctionToParaView(tf) : transferFunctionToJson(tf);
        if (o->out == "-") {
            std::printf("%s\n", text.c_str());
            return 0;
        }
        std::ofstream f(o->out);
        f << text << "\n";
        f.close();
        if (!f) throw IoError(fmt::format("'{}': cannot write the transfer function", o->out));
        return 0;
    };
}

}  // namespace brickray::cli
