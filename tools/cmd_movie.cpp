// brickray movie STORE... -o turn.mp4 | frames/%04d.png: a turntable (--orbit, --frames) or a
// keyframed camera path (--script, the viewer's script format) rendered frame by frame to
// convergence with one renderer, so every frame after the first starts from warm caches; video
// through the ffmpeg command (H.264 in MP4/MKV/MOV), or one PNG per frame.
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "commands.h"
#include "core/log.h"
#include "core/progress.h"
#include "ingest/file_io.h"
#include "render/camera.h"
#include "render/fusion.h"
#include "render/image_io.h"
#include "render/viewer_script.h"
#include "tools/scene.h"

namespace brickray::cli {

namespace {

/// One frame of the movie: the scene to render, and how many times it repeats (script holds).
struct MovieFrame {
    FusionSettings scene;
    int repeat = 1;
};

bool isVideo(const std::string& path) {
    for (const char* ext : {".mp4", ".mkv", ".mov"})
        if (endsWith(path, ext)) return true;
    return false;
}

/// A PNG file pattern with one printf integer conversion (%d, %04d, ...), or "" otherwise.
bool isFramePattern(const std::string& path) {
    if (!endsWith(path, ".png")) return false;
    const size_t p = path.find('%');
    if (p == std::string::npos || path.find('%', p + 1) != std::string::npos) return false;
    size_t q = p + 1;
    while (q < path.size() && std::isdigit(static_cast<unsigned char>(path[q]))) ++q;
    return q < path.size() && path[q] == 'd';
}

std::string framePath(const std::string& pattern, int i) {
    char buf[4096];
    std::snprintf(buf, sizeof buf, pattern.c_str(), i);
    return buf;
}

/// The frames of a turntable: frame i turns the camera by i / n of `degrees` about its up
/// vector around the look-at point (a full 360 loops seamlessly).
std::vector<MovieFrame> orbitFrames(const FusionSettings& scene, double degrees, int n) {
    std::vector<MovieFrame> out;
    for (int i = 0; i < n; ++i) {
        MovieFrame f{scene};
        orbitCamera(f.scene.base.camera, degrees * M_PI / 180 * i / n, 0);
        out.push_back(std::move(f));
    }
    return out;
}

/// The frames of a script: each step applies its settings, moves the camera to its target over
/// its "frames" (0: a cut) and holds there for "hold" frames.
std::vector<MovieFrame> scriptFrames(FusionSettings scene, const ViewerScript& script) {
    std::vector<MovieFrame> out;
    for (const ViewerStep& s : script.steps) {
        if (!s.screenshot.empty() || s.screenshotUi)
            throw UsageError(
                "--script: \"screenshot\" is for the viewer (a movie's frames are "
                "its output)");
        applyScriptStep(scene, s);
        const Camera from = scene.base.camera, to = scriptStepCamera(scene, s, from);
        for (int f = 1; f <= s.frames; ++f) {
            MovieFrame m{scene};
            m.scene.base.camera = lerpCamera(from, to, double(f) / s.frames);
            out.push_back(std::move(m));
        }
        scene.base.camera = to;
        if (s.frames == 0 || s.hold > 0) out.push_back({scene, std::max(1, s.hold)});
    }
    return out;
}

/// An ffmpeg process reading raw RGB frames on stdin and writing `path` (through a temporary
/// name, renamed by finish, so a failed or interrupted movie leaves no file that looks whole).
class VideoWriter {
  public:
    VideoWriter(const std::string& path, uint32_t width, uint32_t height, int fps)
        : mPath(path), mTemp(tempName(path)), mLog(tempName(path) + ".log") {
        const std::string dir = parentDirectory(path);
        if (::access(dir.c_str(), W_OK) != 0)
            throw IoError(
                fmt::format("'{}': cannot write into '{}': {}", path, dir, std::strerror(errno)));
        if (std::system("command -v ffmpeg > /dev/null 2>&1") != 0)
            throw Error(
                fmt::format("'{}': video needs the ffmpeg command (tools/setup.sh "
                            "installs it), or write PNG frames (-o dir/%04d.png)",
                            path));
        // H.264 in yuv420p needs even sizes: an odd edge is padded by one black pixel.
        const std::string cmd = fmt::format(
            "ffmpeg -hide_banner -loglevel error -y -f rawvideo -pix_fmt rgb24 -s {}x{} -r {} "
            "-i - -vf 'pad=ceil(iw/2)*2:ceil(ih/2)*2' -c:v libx264 -pix_fmt yuv420p -crf 18 "
            "{} 2> {}",
            width, height, fps, shellQuoted(mTemp), shellQuoted(mLog));
        std::signal(SIGPIPE, SIG_IGN);  // a dead ffmpeg is a write error, not our death
        mPipe = ::popen(cmd.c_str(), "w");
        if (!mPipe) throwErrno("start ffmpeg for", path, errno);
    }
    ~VideoWriter() {
        if (mPipe) ::pclose(mPipe);
        if (!mDone) removeQuietly(mTemp);
        removeQuietly(mLog);
    }
    void write(const std::vector<uint8_t>& rgb) {
        if (std::fwrite(rgb.data(), 1, rgb.size(), mPipe) != rgb.size())
            throw IoError(fmt::format("'{}': ffmpeg stopped reading frames", mPath));
    }
    void finish() {
        const int status = ::pclose(mPipe);
        mPipe = nullptr;
        if (status != 0) {
            std::ifstream log(mLog);
            std::string line, last;
            while (std::getline(log, line))
                if (!line.empty()) last = line;
            throw IoError(fmt::format("'{}': ffmpeg failed (exit status {}){}", mPath,
                                      WIFEXITED(status) ? WEXITSTATUS(status) : status,
                                      last.empty() ? "" : ": " + last));
        }
        if (std::rename(mTemp.c_str(), mPath.c_str()) != 0)
            throwErrno("rename '" + mTemp + "' to", mPath, errno);
        mDone = true;
    }

  private:
    static std::string shellQuoted(const std::string& s) {
        std::string q = "'";
        for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
        return q + "'";
    }
    static std::string tempName(const std::string& path) {
        const size_t dot = path.rfind('.');
        return path.substr(0, dot) + ".partial" + path.substr(dot);
    }
    std::string mPath, mTemp, mLog;
    FILE* mPipe = nullptr;
    bool mDone = false;
};

/// The image's colour (already over the background) as 8-bit RGB rows, as PNG output rounds.
std::vector<uint8_t> toRgb8(const RenderImage& img) {
    std::vector<uint8_t> out(size_t(img.width) * img.height * 3);
    for (size_t p = 0, n = size_t(img.width) * img.height; p < n; ++p)
        for (int c = 0; c < 3; ++c)
            out[p * 3 + size_t(c)] =
                uint8_t(std::lround(std::clamp(img.rgba[p * 4 + size_t(c)], 0.f, 1.f) * 255.f));
    return out;
}

}  // namespace

Run addMovie(CLI::App& app) {
    struct Opts {
        SceneOptions scene;
        std::string output, script, stats;
        double orbit = 360;
        int frames = 36, fps = 24, maxFrames = 200;
    };
    auto o = std::make_shared<Opts>();
    addSceneOptions(app, o->scene);
    o->scene.modeFixed = false;  // a script may change the mode
    app.add_option("-o,--output", o->output,
                   "turn.mp4 (.mkv, .mov: H.264 through ffmpeg) or frames/%04d.png")
        ->required();
    app.add_option("--orbit", o->orbit, "turntable: degrees turned about the camera's up vector")
        ->capture_default_str();
    app.add_option("--frames", o->frames, "turntable: frames (frame i is turned i/N of --orbit)")
        ->capture_default_str();
    app.add_option("--script", o->script,
                   "a camera path instead: the viewer's script format (eye, look_at, up, view, "
                   "frames, hold, mode, tf, lod_bias, step, shade, hide, show)");
    app.add_option("--fps", o->fps, "video frame rate")->capture_default_str();
    app.add_option("--max-frames", o->maxFrames, "progressive frames at most per movie frame")
        ->capture_default_str();
    app.add_option("--stats", o->stats, "per-frame times and paging statistics as JSON ('-')");
    return [o, &app]() -> int {
        const bool video = isVideo(o->output);
        if (!video && !isFramePattern(o->output))
            throw UsageError(fmt::format(
                "'{}': output must be a video (.mp4, .mkv, .mov) or a PNG pattern with one "
                "frame number (frames/%04d.png)",
                o->output));
        refuseUnless(app, "--orbit", o->script.empty(), "with --script (the script moves)");
        refuseUnless(app, "--frames", o->script.empty(), "with --script (the script moves)");
        refuseUnless(app, "--fps", video, "to PNG frames");
        if (o->frames < 1 || o->frames > 100000) throw UsageError("--frames: 1..100000");
        if (o->fps < 1 || o->fps > 240) throw UsageError("--fps: 1..240");
        if (o->maxFrames < 1) throw UsageError("--max-frames must be at least 1");
        Scene sc = buildScene(o->scene);
        std::vector<MovieFrame> frames;
        if (o->script.empty()) {
            frames = orbitFrames(sc.fusion, o->orbit, o->frames);
        } else {
            std::ifstream in(o->script);
            if (!in) throw UsageError(fmt::format("--script '{}': cannot read it", o->script));
            std::stringstream text;
            text << in.rdbuf();
            frames = scriptFrames(sc.fusion, parseViewerScript(text.str(), o->script));
        }
        uint64_t total = 0;
        for (const MovieFrame& f : frames) total += uint64_t(f.repeat);
        const Camera& cam = sc.fusion.base.camera;
        if (uint64_t(cam.width) * cam.height > 4096ull * 4096)
            throw UsageError("--size: a movie frame is at most 4096x4096 pixels");

        vk::Context ctx;
        FusionRenderer fr(ctx, sc.fusion.layers, sc.pager);
        std::unique_ptr<VideoWriter> writer;
        if (video) {
            writer = std::make_unique<VideoWriter>(o->output, cam.width, cam.height, o->fps);
        } else {
            // The frames' folder is made if it is missing (frames/%04d.png).
            std::error_code ec;
            std::filesystem::create_directories(parentDirectory(o->output), ec);
            if (ec)
                throw IoError(
                    fmt::format("'{}': cannot make its folder: {}", o->output, ec.message()));
        }
        ProgressReporter progress(logLevel() <= LogLevel::Info);
        progress.begin("frames", total);
        nlohmann::json perFrame = nlohmann::json::array();
        int written = 0;
        const auto t0 = std::chrono::steady_clock::now();
        for (const MovieFrame& f : frames) {
            FusionStats rs;
            const auto tf = std::chrono::steady_clock::now();
            RenderImage img = fr.render(f.scene, o->maxFrames, &rs);
            drawAnnotations(img, f.scene.base.camera, sc.annotations, sc.annotationTf);
            const double ms =
                std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - tf)
                    .count();
            perFrame.push_back({{"frame", written},
                                {"render_ms", ms},
                                {"gpu_ms_total", rs.gpuMsTotal},
                                {"frames", rs.frames},
                                {"converged", rs.converged}});
            if (!rs.converged)
                logWarn("movie frame {}: {} frames without completing every wanted brick", written,
                        rs.frames);
            const std::vector<uint8_t> rgb = video ? toRgb8(img) : std::vector<uint8_t>();
            for (int r = 0; r < f.repeat; ++r, ++written) {
                if (video)
                    writer->write(rgb);
                else
                    writeImage(framePath(o->output, written), img);
                progress.update(1, 0);
            }
        }
        if (writer) writer->finish();
        progress.end();
        const double totalMs =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                .count();
        std::vector<double> later;
        for (size_t i = 1; i < perFrame.size(); ++i)
            later.push_back(perFrame[i]["render_ms"].get<double>());
        if (!o->stats.empty()) {
            nlohmann::json st;
            st["output"] = o->output;
            st["frames"] = written;
            st["rendered"] = perFrame.size();
            st["image"] = {cam.width, cam.height};
            st["device"] = ctx.deviceName();
            st["total_ms"] = totalMs;
            st["first_frame_ms"] = perFrame.empty() ? 0.0 : perFrame[0]["render_ms"].get<double>();
            st["later_frames_median_ms"] = median(later);
            st["per_frame"] = perFrame;
            writeStatsJson(o->stats, st);
        }
        logInfo("wrote {} frames ({}x{}) to '{}' in {:.1f} s", written, cam.width, cam.height,
                o->output, totalMs / 1000);
        return 0;
    };
}

}  // namespace brickray::cli
