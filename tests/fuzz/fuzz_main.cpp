// libFuzzer entry point; the target is chosen at build time (BRICKRAY_FUZZ_TARGET).
#include "tests/fuzz/fuzz_targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    brickray::fuzz::run(brickray::fuzz::targetFromName(BRICKRAY_FUZZ_TARGET), data, size);
    return 0;
}
