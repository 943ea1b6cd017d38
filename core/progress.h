#pragma once
/// Progress bar on stderr for long work (done/total, rate, ETA), in the manner of pbrt's
/// ProgressReporter. Silent when disabled or when stderr is not a terminal. A callback (e.g. a
/// front end's own progress display) sees the same phases and counts, whatever the terminal.
#include <atomic>
#include <chrono>
#include <functional>
#include <mutex>
#include <string>

namespace brickray {

/// Called with the phase, the units done and the phase's total: at most ten times a second
/// while a phase runs, and once at its end (done == total). From whichever thread updates.
using ProgressCallback =
    std::function<void(const std::string& phase, uint64_t done, uint64_t total)>;

class ProgressReporter {
  public:
    explicit ProgressReporter(bool enabled, ProgressCallback callback = {});
    ~ProgressReporter();
    /// Starts a phase ("level 0") with a total of work units and a byte total for the rate.
    void begin(const std::string& phase, uint64_t totalUnits);
    /// Adds done units and processed bytes; redraws at most ten times a second.
    void update(uint64_t units, uint64_t bytes);
    void end();

  private:
    void draw(bool final);
    bool mEnabled;
    ProgressCallback mCallback;
    std::mutex mMutex;
    std::string mPhase;
    uint64_t mTotal = 0;
    std::atomic<uint64_t> mDone{0}, mBytes{0};
    std::chrono::steady_clock::time_point mStart, mLastDraw, mLastCall;
};

}  // namespace brickray
