#include "core/error.h"

#include <cstring>

namespace brickray {

void throwErrno(const std::string& operation, const std::string& path, int errnum) {
    throw IoError(fmt::format("{} '{}': {}", operation, path, std::strerror(errnum)));
}

}  // namespace brickray
