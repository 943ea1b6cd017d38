#include "paging/brick_provider.h"

#include <chrono>
#include <thread>

#include "core/log.h"
#include "core/morton.h"

namespace brickray {

const char* errorCodeName(ErrorCode c) {
    switch (c) {
        case ErrorCode::Ok:
            return "ok";
        case ErrorCode::NotFound:
            return "not found";
        case ErrorCode::Corrupt:
            return "corrupt";
        case ErrorCode::Io:
            return "i/o error";
        case ErrorCode::OverBudget:
            return "over budget";
        case ErrorCode::Cancelled:
            return "cancelled";
        case ErrorCode::Internal:
            return "internal error";
    }
    return "?";
}

uint64_t StoreBrickProvider::badBricks() const {
    std::lock_guard<std::mutex> lock(mBadMutex);
    return mBad.size();
}

void StoreBrickProvider::setStore(const Store& store) {
    std::lock_guard<std::mutex> lock(mBadMutex);
    mStore = &store;
    mBad.clear();
}

Result<Unit> StoreBrickProvider::read(const BrickKey& key, void* dst) {
    {
        std::lock_guard<std::mutex> lock(mBadMutex);
        if (mBad.count(key))
            return Result<Unit>::failure(ErrorCode::Corrupt, "brick previously found corrupt");
    }
    if (key.level >= uint32_t(mStore->meta().levelCount()))
        return Result<Unit>::failure(ErrorCode::NotFound, "no such level");
    const BrickRecord* r = mStore->find(int(key.level), mortonDecode(key.morton));
    if (!r) return Result<Unit>::failure(ErrorCode::NotFound, "background brick");
    if (uint32_t d = mDelayUs.load()) std::this_thread::sleep_for(std::chrono::microseconds(d));
    if (mFaults) {
        const ErrorCode c = mFaults(key);
        if (c != ErrorCode::Ok)
            return Result<Unit>::failure(c, fmt::format("injected fault reading brick level {} "
                                                        "morton {}",
                                                        key.level, key.morton));
    }
    try {
        mStore->readBrick(int(key.level), *r, dst);
        mBytesRead += r->size;
        return Unit{};
    } catch (const FormatError& e) {
        bool first;
        {
            std::lock_guard<std::mutex> lock(mBadMutex);
            first = mBad.insert(key).second;
        }
        if (first) logWarn("{} (treated as missing; its ancestors are drawn instead)", e.what());
        return Result<Unit>::failure(ErrorCode::Corrupt, e.what());
    } catch (const Error& e) {
        return Result<Unit>::failure(ErrorCode::Io, e.what());
    }
}

}  // namespace brickray
