#pragma once
/// Progress bar on stderr for long work (done/total, rate, ETA), in the manner of pbrt's
/// ProgressReporter. Silent when disabled or when stderr is not a terminal.
#include <atomic>
#include <chrono>
#include <mutex>
#include <string>

namespace brickray {

class ProgressReporter {
  public:
    ProgressReporter(bool enabled);
    ~ProgressReporter();
    /// Starts a phase ("level 0") with a total of work units and a byte total for the rate.
    void begin(const std::string& phase, uint64_t totalUnits);
    /// Adds done units and processed bytes; redraws at most ten times a second.
    void update(uint64_t units, uint64_t bytes);
    void end();

  private:
    void draw(bool final);
    bool mEnabled;
    std::mutex mMutex;
    std::string mPhase;
    uint64_t mTotal = 0;
    std::atomic<uint64_t> mDone{0}, mBytes{0};
    std::chrono::steady_clock::time_point mStart, mLastDraw;
};

}  // namespace brickray
