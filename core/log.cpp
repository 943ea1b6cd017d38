#include "core/log.h"

#include <cstdio>

namespace brickray {

namespace {
LogLevel gLevel = LogLevel::Info;
}
LogLevel logLevel() { return gLevel; }
void setLogLevel(LogLevel level) { gLevel = level; }
void logMessage(LogLevel level, const std::string& text) {
    const char* tag = level == LogLevel::Warn    ? "warning: "
                      : level == LogLevel::Error ? "error: "
                                                 : "";
    std::fprintf(stderr, "%s%s\n", tag, text.c_str());
}

}  // namespace brickray
