#include "core/progress.h"

#include <fmt/format.h>
#include <unistd.h>

#include <cstdio>

namespace brickray {

ProgressReporter::ProgressReporter(bool enabled) : mEnabled(enabled && ::isatty(2)) {}
ProgressReporter::~ProgressReporter() { end(); }

void ProgressReporter::begin(const std::string& phase, uint64_t totalUnits) {
    end();
    std::lock_guard<std::mutex> lock(mMutex);
    mPhase = phase;
    mTotal = totalUnits;
    mDone = 0;
    mBytes = 0;
    mStart = mLastDraw = std::chrono::steady_clock::now();
}

void ProgressReporter::update(uint64_t units, uint64_t bytes) {
    mDone += units;
    mBytes += bytes;
    if (!mEnabled) return;
    auto now = std::chrono::steady_clock::now();
    std::lock_guard<std::mutex> lock(mMutex);
    if (now - mLastDraw < std::chrono::milliseconds(100)) return;
    mLastDraw = now;
    draw(false);
}

void ProgressReporter::end() {
    if (!mEnabled || mPhase.empty()) return;
    std::lock_guard<std::mutex> lock(mMutex);
    draw(true);
    std::fputc('\n', stderr);
    mPhase.clear();
}

void ProgressReporter::draw(bool final) {
    double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - mStart).count();
    uint64_t done = final ? mTotal : std::min<uint64_t>(mDone, mTotal);
    double frac = mTotal ? double(done) / double(mTotal) : 1.0;
    const int width = 30;
    int fill = int(frac * width);
    std::string bar(size_t(fill), '#');
    bar.resize(width, ' ');
    double mbps = secs > 0 ? double(mBytes) / secs / (1 << 20) : 0;
    double eta = frac > 0 && !final ? secs * (1 - frac) / frac : 0;
    std::fprintf(stderr, "\r%-10s [%s] %llu/%llu bricks %7.1f MB/s %s %5.0fs ", mPhase.c_str(),
                 bar.c_str(), static_cast<unsigned long long>(done),
                 static_cast<unsigned long long>(mTotal), mbps, final ? "time" : "ETA",
                 final ? secs : eta);
    std::fflush(stderr);
}

}  // namespace brickray
