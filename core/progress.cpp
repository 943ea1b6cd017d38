#include "core/progress.h"

#include <fmt/format.h>
#include <unistd.h>

#include <cstdio>

namespace brickray {

ProgressReporter::ProgressReporter(bool enabled, ProgressCallback callback)
    : mEnabled(enabled && ::isatty(2)), mCallback(std::move(callback)) {}
ProgressReporter::~ProgressReporter() { end(); }

void ProgressReporter::begin(const std::string& phase, uint64_t totalUnits) {
    end();
    std::lock_guard<std::mutex> lock(mMutex);
    mPhase = phase;
    mTotal = totalUnits;
    mDone = 0;
    mBytes = 0;
    mStart = mLastDraw = mLastCall = std::chrono::steady_clock::now();
}

void ProgressReporter::update(uint64_t units, uint64_t bytes) {
    mDone += units;
    mBytes += bytes;
    if (!mEnabled && !mCallback) return;
    auto now = std::chrono::steady_clock::now();
    std::lock_guard<std::mutex> lock(mMutex);
    if (mCallback && now - mLastCall >= std::chrono::milliseconds(100)) {
        mLastCall = now;
        mCallback(mPhase, std::min<uint64_t>(mDone, mTotal), mTotal);
    }
    if (!mEnabled) return;
    if (now - mLastDraw < std::chrono::milliseconds(100)) return;
    mLastDraw = now;
    draw(false);
}

void ProgressReporter::end() {
    if (mPhase.empty()) return;
    std::lock_guard<std::mutex> lock(mMutex);
    if (mCallback) mCallback(mPhase, mTotal, mTotal);
    if (!mEnabled) {
        mPhase.clear();
        return;
    }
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
