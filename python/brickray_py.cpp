// The Python module `brickray`: open stores (metadata, histogram, voxels of a level or box as
// numpy arrays), ingest files or numpy arrays (with a progress callback), and render with the
// `render` command's scene options as keyword arguments (a renderer keeps its device, paged
// bricks and pipelines between calls). Options are the CLI's: they are parsed by the same code,
// so a keyword argument means what its flag means and is refused where the flag would be.
// Errors are Python exceptions carrying the CLI's message, with settings named as keywords.
// The GIL is released while voxels are read, stores built and images rendered.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstring>
#include <mutex>
#include <regex>

#include "core/error.h"
#include "core/log.h"
#include "ingest/store_format.h"
#include "ingest/store_reader.h"
#include "ingest/volume_source.h"
#include "render/image_io.h"
#include "tools/commands.h"
#include "tools/flags.h"
#include "tools/scene.h"
#include "tools/scene_render.h"

namespace py = pybind11;
using namespace pybind11::literals;

namespace brickray::python {

namespace {

PyObject* gError = nullptr;
PyObject* gUsageError = nullptr;
PyObject* gIoError = nullptr;
PyObject* gFormatError = nullptr;
/// The command whose options a call takes ("render", "ingest"): names settings in messages.
thread_local std::string gCommand = "render";

/// A CLI message with its flags ("--lod-bias") named as the keywords that set them
/// ("lod_bias").
std::string keywordNames(const std::string& message) {
    static const std::regex flag("--([a-z][a-z0-9-]*)");
    std::string out;
    auto last = message.cbegin();
    for (auto it = std::sregex_iterator(message.begin(), message.end(), flag);
         it != std::sregex_iterator(); ++it) {
        out.append(last, message.cbegin() + it->position());
        std::string name = (*it)[1];
        for (char& c : name)
            if (c == '-') c = '_';
        out += name;
        last = message.cbegin() + it->position() + it->length();
    }
    out.append(last, message.cend());
    return out;
}

std::string pyMessage(const std::exception& e) { return keywordNames(cli::messageOf(gCommand, e)); }

/// A Python value as the text of a flag's value: numbers as Python writes them, sequences of
/// numbers joined by commas ("1,2,3"), a Store as its path.
std::string valueText(py::handle v);

bool isNumber(py::handle v) {
    return !py::isinstance<py::bool_>(v) &&
           (py::isinstance<py::int_>(v) || py::isinstance<py::float_>(v) ||
            py::hasattr(v, "__index__") || py::hasattr(v, "__float__")) &&
           !py::isinstance<py::str>(v);
}

bool isNumberSequence(py::handle v) {
    if (py::isinstance<py::str>(v) || !py::isinstance<py::sequence>(v)) return false;
    py::sequence s = py::reinterpret_borrow<py::sequence>(v);
    if (s.size() == 0) return false;
    for (py::handle x : s)
        if (!isNumber(x)) return false;
    return true;
}

struct PyStore;

std::string valueText(py::handle v) {
    if (py::isinstance<py::str>(v)) return v.cast<std::string>();
    if (py::hasattr(v, "_brickray_path")) return v.attr("_brickray_path").cast<std::string>();
    if (py::hasattr(v, "__fspath__")) return py::str(v.attr("__fspath__")()).cast<std::string>();
    if (py::isinstance<py::array>(v)) return valueText(v.attr("tolist")());
    if (isNumberSequence(v)) {
        std::string out;
        for (py::handle x : py::reinterpret_borrow<py::sequence>(v))
            out += (out.empty() ? "" : ",") + valueText(x);
        return out;
    }
    if (py::isinstance<py::float_>(v)) return py::repr(v).cast<std::string>();
    if (isNumber(v)) return py::str(v).cast<std::string>();
    throw UsageError(
        fmt::format("a value of type {} is not an option value (use a string, a "
                    "number or a sequence of numbers)",
                    py::str(py::type::of(v).attr("__name__")).cast<std::string>()));
}

/// Keyword arguments as the command line flags they stand for: name_with_underscores=value is
/// --name-with-underscores VALUE; True is the bare flag, False and None leave it out; a dict
/// {"vol": value} is "--name vol=value" per entry; a list of non-numbers repeats the flag.
std::vector<std::string> flagsOf(const py::dict& kwargs) {
    std::vector<std::string> args;
    for (auto [k, v] : kwargs) {
        std::string name = py::str(k).cast<std::string>();
        for (char& c : name)
            if (c == '_') c = '-';
        const std::string flag = "--" + name;
        if (v.is_none()) continue;
        if (py::isinstance<py::bool_>(v)) {
            if (v.cast<bool>()) args.push_back(flag);
            continue;
        }
        if (py::isinstance<py::dict>(v)) {
            for (auto [vol, x] : py::reinterpret_borrow<py::dict>(v)) {
                args.push_back(flag);
                args.push_back(valueText(vol) + "=" + valueText(x));
            }
            continue;
        }
        if (!py::isinstance<py::str>(v) && py::isinstance<py::sequence>(v) &&
            !isNumberSequence(v) && !py::hasattr(v, "__fspath__")) {
            for (py::handle x : py::reinterpret_borrow<py::sequence>(v)) {
                args.push_back(flag);
                args.push_back(valueText(x));
            }
            continue;
        }
        args.push_back(flag);
        args.push_back(valueText(v));
    }
    return args;
}

/// Parses "COMMAND args..." on app (CLI11 errors become UsageError with keyword names).
void parseArgs(CLI::App& app, const std::string& command, const std::vector<std::string>& args) {
    std::vector<const char*> argv = {command.c_str()};
    for (const std::string& a : args) argv.push_back(a.c_str());
    try {
        app.parse(int(argv.size()), argv.data());
    } catch (const CLI::ParseError& e) {
        std::string m = e.what();
        if (m.find("not expected") != std::string::npos && m.find(": ") != std::string::npos)
            m = fmt::format("unknown option {} (not an option of `brickray {}`)",
                            m.substr(m.find(": ") + 2), command);
        throw UsageError(m);
    }
}

py::object fromJson(const nlohmann::json& j) {
    return py::module_::import("json").attr("loads")(j.dump());
}

py::dtype dtypeOf(DType t) {
    switch (t) {
        case DType::UInt8:
            return py::dtype::of<uint8_t>();
        case DType::UInt16:
            return py::dtype::of<uint16_t>();
        case DType::Int16:
            return py::dtype::of<int16_t>();
        default:
            return py::dtype::of<float>();
    }
}

py::array_t<double> matrixOf(const Mat4& m) {
    py::array_t<double> a({4, 4});
    auto r = a.mutable_unchecked<2>();
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) r(i, j) = m(i, j);
    return a;
}

Mat4 matrixFrom(py::handle h) {
    py::array_t<double, py::array::c_style | py::array::forcecast> a =
        py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(h);
    if (!a || a.ndim() != 2 || a.shape(0) != 4 || a.shape(1) != 4)
        throw UsageError("affine: expected a 4x4 matrix (voxel (x, y, z, 1) -> world mm)");
    Mat4 m;
    auto r = a.unchecked<2>();
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) m(i, j) = r(i, j);
    if (m(3, 0) != 0 || m(3, 1) != 0 || m(3, 2) != 0 || m(3, 3) != 1)
        throw UsageError("affine: the last row must be 0, 0, 0, 1");
    (void)m.inverseAffine();  // singular: an Error naming it
    return m;
}

struct PyStore {
    std::shared_ptr<Store> store;
};

/// A C-contiguous (z, y, x) array in memory as an ingest source.
class ArraySource : public VolumeSource {
  public:
    ArraySource(const char* data, VolumeInfo info) : mData(data), mInfo(std::move(info)) {}
    const VolumeInfo& info() const override { return mInfo; }
    bool threadSafe() const override { return true; }
    void read(const Box3& box, void* dst) override {
        const size_t vb = dtypeBytes(mInfo.dtype);
        const Vec3i& d = mInfo.dims;
        const size_t row = size_t(box.extent(0)) * vb;
        char* out = static_cast<char*>(dst);
        for (int64_t z = box.lo[2]; z < box.hi[2]; ++z)
            for (int64_t y = box.lo[1]; y < box.hi[1]; ++y) {
                const size_t at =
                    ((size_t(z) * size_t(d[1]) + size_t(y)) * size_t(d[0]) + size_t(box.lo[0])) *
                    vb;
                std::memcpy(out, mData + at, row);
                out += row;
            }
    }

  private:
    const char* mData;
    VolumeInfo mInfo;
};

/// A Python progress callable called from the builder's threads (taking the GIL); the first
/// exception it raises is kept (and raised after the ingest) and stops further calls.
struct ProgressRelay {
    py::object callable;
    std::mutex mutex;
    std::unique_ptr<py::error_already_set> error;
    ProgressCallback callback() {
        if (callable.is_none()) return {};
        return [this](const std::string& phase, uint64_t done, uint64_t total) {
            std::lock_guard<std::mutex> lock(mutex);
            if (error) return;
            py::gil_scoped_acquire gil;
            try {
                callable(phase, done, total);
            } catch (py::error_already_set& e) {
                error = std::make_unique<py::error_already_set>(std::move(e));
            }
        };
    }
};

/// Runs an ingest with its options as keywords (`ingest`'s flags) and an optional source.
py::object runIngest(const std::string& input, const std::string& output, const py::dict& kwargs,
                     py::object progress, VolumeSource* source) {
    gCommand = "ingest";
    CLI::App app{"brickray ingest"};
    cli::IngestOptions o;
    cli::addIngestOptions(app, o);
    std::vector<std::string> args = {input, "-o", output};
    for (const std::string& a : flagsOf(kwargs)) args.push_back(a);
    parseArgs(app, "ingest", args);
    ProgressRelay relay{progress};
    cli::IngestHooks hooks{relay.callback(), source};
    nlohmann::json summary;
    {
        py::gil_scoped_release release;
        summary = cli::runIngest(o, app, hooks);
    }
    if (relay.error) throw std::move(*relay.error);
    return fromJson(summary);
}

/// The renderer objects of Python: one SceneRenderer (its device and caches) per object.
struct PyRenderer {
    cli::SceneRenderer renderer;
    std::mutex mutex;  // one render at a time per renderer

    py::tuple render(const py::args& stores, const py::kwargs& kwargs) {
        gCommand = "render";
        auto app = std::make_unique<CLI::App>("brickray render");
        cli::SceneOptions so;
        cli::addSceneOptions(*app, so);
        int maxFrames = 200;
        bool reference = false;
        app->add_option("--max-frames", maxFrames);
        app->add_flag("--reference", reference);
        std::vector<std::string> args;
        if (stores.size() == 0) throw UsageError("render: give at least one store");
        for (py::handle s : stores) args.push_back(valueText(s));
        for (const std::string& a : flagsOf(kwargs)) args.push_back(a);
        parseArgs(*app, "render", args);
        if (maxFrames < 1) throw UsageError("--max-frames must be at least 1");
        RenderImage img;
        nlohmann::json st;
        {
            py::gil_scoped_release release;
            std::lock_guard<std::mutex> lock(mutex);
            cli::Scene sc = cli::buildScene(so);
            ProgressReporter quiet(false);
            img = renderer.render(std::move(sc), maxFrames, reference, quiet, st);
        }
        py::array_t<float> out({size_t(img.height), size_t(img.width), size_t(4)});
        std::memcpy(out.mutable_data(), img.rgba.data(), img.rgba.size() * sizeof(float));
        return py::make_tuple(out, fromJson(st));
    }
};

}  // namespace

}  // namespace brickray::python

using namespace brickray;
using namespace brickray::python;

PYBIND11_MODULE(brickray, m) {
    m.doc() =
        "brickray: out-of-core volume rendering. Store(path) opens a brick store; ingest() and "
        "ingest_array() build one; Renderer().render(*stores, **options) renders with the "
        "`brickray render` options as keywords (--lod-bias 0.5 is lod_bias=0.5). Arrays are "
        "indexed [z, y, x] (x fastest, as stored).";
    m.attr("__version__") = "0.1.0";
    setLogLevel(LogLevel::Warn);

    gError = PyErr_NewException("brickray.Error", PyExc_RuntimeError, nullptr);
    py::object usageBases = py::make_tuple(py::handle(gError), py::handle(PyExc_ValueError));
    gUsageError = PyErr_NewException("brickray.UsageError", usageBases.ptr(), nullptr);
    py::object ioBases = py::make_tuple(py::handle(gError), py::handle(PyExc_OSError));
    gIoError = PyErr_NewException("brickray.IoError", ioBases.ptr(), nullptr);
    gFormatError = PyErr_NewException("brickray.FormatError", gError, nullptr);
    m.attr("Error") = py::handle(gError);
    m.attr("UsageError") = py::handle(gUsageError);
    m.attr("IoError") = py::handle(gIoError);
    m.attr("FormatError") = py::handle(gFormatError);
    py::register_exception_translator([](std::exception_ptr p) {
        try {
            if (p) std::rethrow_exception(p);
        } catch (const UsageError& e) {
            PyErr_SetString(gUsageError, pyMessage(e).c_str());
        } catch (const IoError& e) {
            PyErr_SetString(gIoError, pyMessage(e).c_str());
        } catch (const FormatError& e) {
            PyErr_SetString(gFormatError, pyMessage(e).c_str());
        } catch (const Error& e) {
            PyErr_SetString(gError, pyMessage(e).c_str());
        }
    });

    m.def(
        "set_log_level",
        [](const std::string& level) {
            static const std::map<std::string, LogLevel> kLevels = {{"debug", LogLevel::Debug},
                                                                    {"info", LogLevel::Info},
                                                                    {"warn", LogLevel::Warn},
                                                                    {"error", LogLevel::Error},
                                                                    {"silent", LogLevel::Silent}};
            auto it = kLevels.find(level);
            if (it == kLevels.end())
                throw UsageError(
                    fmt::format("log level '{}': one of debug, info, warn, error, silent", level));
            setLogLevel(it->second);
        },
        "level"_a,
        "Messages on stderr: debug, info (the CLI's default), warn (default), error, silent.");

    py::class_<PyStore>(m, "Store", "A brick store (.brk), opened and validated.")
        .def(py::init([](py::object path) {
                 const std::string p = valueText(path);
                 return PyStore{std::shared_ptr<Store>(Store::open(p))};
             }),
             "path"_a)
        .def_property_readonly("path", [](const PyStore& s) { return s.store->path(); })
        .def_property_readonly("_brickray_path", [](const PyStore& s) { return s.store->path(); })
        .def_property_readonly(
            "meta",
            [](const PyStore& s) {
                return fromJson(nlohmann::json::parse(metaToJson(s.store->meta())));
            },
            "the store's metadata (FORMAT.md), as a dict")
        .def_property_readonly("levels",
                               [](const PyStore& s) { return s.store->meta().levelCount(); })
        .def_property_readonly(
            "shape",
            [](const PyStore& s) {
                const Vec3i& d = s.store->meta().dims;
                return py::make_tuple(d[2], d[1], d[0]);
            },
            "level 0's (z, y, x) voxels")
        .def(
            "level_shape",
            [](const PyStore& s, int level) {
                const StoreMeta& m = s.store->meta();
                if (level < 0 || level >= m.levelCount())
                    throw UsageError(fmt::format("level {}: the store has levels 0..{}", level,
                                                 m.levelCount() - 1));
                const Vec3i& d = m.levels[size_t(level)].dims;
                return py::make_tuple(d[2], d[1], d[0]);
            },
            "level"_a)
        .def_property_readonly("dtype",
                               [](const PyStore& s) { return dtypeOf(s.store->meta().dtype); })
        .def_property_readonly(
            "affine", [](const PyStore& s) { return matrixOf(s.store->meta().affine); },
            "level 0 voxel (x, y, z, 1) -> world mm (RAS+)")
        .def_property_readonly(
            "value_scale_offset",
            [](const PyStore& s) {
                return py::make_tuple(s.store->meta().valueScale, s.store->meta().valueOffset);
            },
            "data = stored * scale + offset")
        .def(
            "histogram",
            [](const PyStore& s) {
                const StoreMeta& m = s.store->meta();
                const Histogram& h = m.histogram;
                py::array_t<uint64_t> counts(h.counts.size());
                std::copy(h.counts.begin(), h.counts.end(), counts.mutable_data());
                return py::make_tuple(counts, h.lo * m.valueScale + m.valueOffset,
                                      h.hi * m.valueScale + m.valueOffset);
            },
            "level 0's histogram: (counts, lo, hi), the bins evenly over [lo, hi] in data units")
        .def(
            "extract",
            [](const PyStore& s, int level, py::object box, bool dataUnits) {
                const StoreMeta& m = s.store->meta();
                if (level < 0 || level >= m.levelCount())
                    throw UsageError(fmt::format("level {}: the store has levels 0..{}", level,
                                                 m.levelCount() - 1));
                const Vec3i& d = m.levels[size_t(level)].dims;
                Box3 b{{0, 0, 0}, d};
                if (!box.is_none()) {
                    auto seq = box.cast<std::vector<std::vector<int64_t>>>();
                    if (seq.size() != 2 || seq[0].size() != 3 || seq[1].size() != 3)
                        throw UsageError(
                            "box: ((x0, y0, z0), (x1, y1, z1)), half-open, in the "
                            "level's voxels");
                    for (int a = 0; a < 3; ++a) {
                        b.lo[size_t(a)] = seq[0][size_t(a)];
                        b.hi[size_t(a)] = seq[1][size_t(a)];
                        if (b.lo[size_t(a)] < 0 || b.hi[size_t(a)] > d[size_t(a)] ||
                            b.lo[size_t(a)] >= b.hi[size_t(a)])
                            throw UsageError(fmt::format(
                                "box: axis {} [{}, {}) is empty or outside the level's 0..{}", a,
                                b.lo[size_t(a)], b.hi[size_t(a)], d[size_t(a)]));
                    }
                }
                py::array out(dtypeOf(m.dtype),
                              {size_t(b.extent(2)), size_t(b.extent(1)), size_t(b.extent(0))});
                void* dst = out.mutable_data();
                {
                    py::gil_scoped_release release;
                    s.store->readRegion(level, b, dst);
                }
                if (!dataUnits) return out;
                py::array_t<float> f = out.attr("astype")("float32");
                float* p = f.mutable_data();
                for (ssize_t i = 0; i < f.size(); ++i)
                    p[i] = float(p[i] * m.valueScale + m.valueOffset);
                return py::array(f);
            },
            "level"_a = 0, "box"_a = py::none(), "data_units"_a = false,
            "voxels of a level (or a box ((x0, y0, z0), (x1, y1, z1)) of it) as a [z, y, x] "
            "array of the stored type, or float32 data units")
        .def("__fspath__", [](const PyStore& s) { return s.store->path(); })
        .def("__repr__", [](const PyStore& s) {
            const StoreMeta& m = s.store->meta();
            return fmt::format("brickray.Store('{}': {}x{}x{} {}, {} levels)", s.store->path(),
                               m.dims[0], m.dims[1], m.dims[2], dtypeName(m.dtype), m.levelCount());
        });

    m.def(
        "ingest",
        [](py::object input, py::object output, py::object progress, py::kwargs kwargs) {
            return runIngest(valueText(input), valueText(output), kwargs, progress, nullptr);
        },
        "input"_a, "output"_a, py::kw_only(), "progress"_a = py::none(),
        "Ingests a volume file (any input `brickray ingest` takes) into a store; keywords are "
        "ingest's flags (compress='zstd', force=True, memory_budget='1G', ...). progress(phase, "
        "done, total) is called as the work goes. Returns the summary `ingest --json` prints.");

    m.def(
        "ingest_array",
        [](py::object array, py::object output, py::object spacing, py::object origin,
           py::object affine, py::object progress, py::kwargs kwargs) {
            py::module_ np = py::module_::import("numpy");
            py::array a = np.attr("ascontiguousarray")(np.attr("asarray")(array));
            if (!a.dtype().attr("isnative").cast<bool>())  // e.g. '>u2': to this machine's order
                a = a.attr("astype")(a.dtype().attr("newbyteorder")("="));
            if (a.ndim() != 3)
                throw UsageError(fmt::format("array: expected 3 dimensions [z, y, x], got shape {}",
                                             py::str(a.attr("shape")).cast<std::string>()));
            VolumeInfo info;
            std::vector<std::string> notes;
            const std::string kind = py::str(a.dtype().attr("name")).cast<std::string>();
            if (kind == "uint8" || kind == "bool") {
                info.dtype = DType::UInt8;
                if (kind == "bool") a = a.attr("astype")("uint8");
            } else if (kind == "uint16") {
                info.dtype = DType::UInt16;
            } else if (kind == "int16" || kind == "int8") {
                info.dtype = DType::Int16;
                if (kind == "int8") a = a.attr("astype")("int16");
            } else if (kind == "float32") {
                info.dtype = DType::Float32;
            } else if (a.dtype().kind() == 'f' || a.dtype().kind() == 'i' ||
                       a.dtype().kind() == 'u') {
                info.dtype = DType::Float32;
                a = a.attr("astype")("float32");
                notes.push_back(kind + " stored as float32");
            } else {
                throw UsageError(fmt::format("array: dtype {} is not a number type", kind));
            }
            info.dims = {a.shape(2), a.shape(1), a.shape(0)};
            for (int64_t d : info.dims)
                if (d < 1) throw UsageError("array: every axis needs at least one voxel");
            if (!affine.is_none()) {
                if (!spacing.is_none() || !origin.is_none())
                    throw UsageError("affine: give either affine or spacing/origin");
                info.affine = matrixFrom(affine);
            } else {
                const auto sp = spacing.is_none() ? std::vector<double>{1, 1, 1}
                                                  : spacing.cast<std::vector<double>>();
                const auto og = origin.is_none() ? std::vector<double>{0, 0, 0}
                                                 : origin.cast<std::vector<double>>();
                if (sp.size() != 3 || og.size() != 3)
                    throw UsageError("spacing, origin: three numbers each (x, y, z) in mm");
                for (double s : sp)
                    if (!(s > 0) || !std::isfinite(s))
                        throw UsageError("spacing: voxel sizes in mm must be positive");
                info.affine =
                    Mat4::translate(og[0], og[1], og[2]) * Mat4::scale(sp[0], sp[1], sp[2]);
            }
            info.sourcePath = "numpy array";
            info.sourceFormat = "array";
            info.notes = notes;
            ArraySource src(static_cast<const char*>(a.data()), info);
            return runIngest("numpy array", valueText(output), kwargs, progress, &src);
        },
        "array"_a, "output"_a, py::kw_only(), "spacing"_a = py::none(), "origin"_a = py::none(),
        "affine"_a = py::none(), "progress"_a = py::none(),
        "Ingests a 3D array indexed [z, y, x] (or any object with __array__) into a store. "
        "spacing and origin (x, y, z, mm) or a 4x4 affine (voxel (x, y, z, 1) -> world) place "
        "it; other keywords are ingest's flags (downsample='mode' for label ids, force=True, "
        "...). Returns the ingest summary.");

    py::class_<PyRenderer>(m, "Renderer",
                           "A renderer that keeps its device, paged bricks and pipelines between "
                           "renders of the same stores.")
        .def(py::init<>())
        .def("render", &PyRenderer::render,
             "Renders stores (paths or Store objects; several are fused) with `brickray "
             "render`'s options as keywords: mode='mip', tf='mri' or tf={'pet': 'hot'}, "
             "size=(512, 512), eye=(x, y, z), lod_bias=0.5, shade=True, reference=True (the CPU "
             "reference), max_frames=200, ... Returns (image, stats): an [height, width, 4] "
             "float32 RGBA array (the colour a PNG of `render` holds) and the dict `render "
             "--stats` writes.")
        .def_property_readonly("device",
                               [](const PyRenderer& r) { return r.renderer.deviceName(); });

    m.def(
        "slice",
        [](const py::args& stores, const py::kwargs& kwargs) {
            gCommand = "slice";
            CLI::App app{"brickray slice"};
            cli::SliceOptions so;
            cli::addSliceOptions(app, so);
            std::vector<std::string> args;
            if (stores.size() == 0) throw UsageError("slice: give at least one store");
            for (py::handle s : stores) args.push_back(valueText(s));
            for (const std::string& a : flagsOf(kwargs)) args.push_back(a);
            parseArgs(app, "slice", args);
            RenderImage img;
            {
                py::gil_scoped_release release;
                img = cli::sliceImage(so, app);
            }
            py::array_t<float> out({size_t(img.height), size_t(img.width), size_t(4)});
            std::memcpy(out.mutable_data(), img.rgba.data(), img.rgba.size() * sizeof(float));
            return out;
        },
        "A slice through stores (paths or Store objects; several are fused) with `brickray "
        "slice`'s options as keywords: plane='axial'|'coronal'|'sagittal'|(A, B, C, D), at=mm, "
        "pixel=mm, window=(lo, hi), labels='aal', annotate='orientation', ... Returns an "
        "[height, width, 4] float32 RGBA array.");

    m.def(
        "write_image",
        [](const std::string& path,
           py::array_t<float, py::array::c_style | py::array::forcecast> image, int bits) {
            if (image.ndim() != 3 || image.shape(2) != 4)
                throw UsageError("image: expected an [height, width, 4] RGBA array");
            RenderImage img;
            img.height = uint32_t(image.shape(0));
            img.width = uint32_t(image.shape(1));
            img.rgba.assign(image.data(), image.data() + image.size());
            img.aux.assign(img.rgba.size(), 0.f);
            py::gil_scoped_release release;
            writeImage(path, img, bits);
        },
        "path"_a, "image"_a, "bits"_a = 8,
        "Writes an RGBA image as `render` does (.png 8 or 16 bits, .exr).");
}
