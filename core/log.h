#pragma once
/// One small logging facility. Library code never prints to stdout: messages go to stderr,
/// filtered by a global level (tools set it from --quiet / --verbose).
#include <fmt/format.h>

#include <cstdio>

namespace brickray {

enum class LogLevel { Debug = 0, Info = 1, Warn = 2, Error = 3, Silent = 4 };

LogLevel logLevel();
void setLogLevel(LogLevel level);
void logMessage(LogLevel level, const std::string& text);

template <typename... Args>
void logWarn(fmt::format_string<Args...> f, Args&&... args) {
    if (logLevel() <= LogLevel::Warn)
        logMessage(LogLevel::Warn, fmt::format(f, std::forward<Args>(args)...));
}
template <typename... Args>
void logInfo(fmt::format_string<Args...> f, Args&&... args) {
    if (logLevel() <= LogLevel::Info)
        logMessage(LogLevel::Info, fmt::format(f, std::forward<Args>(args)...));
}
template <typename... Args>
void logDebug(fmt::format_string<Args...> f, Args&&... args) {
    if (logLevel() <= LogLevel::Debug)
        logMessage(LogLevel::Debug, fmt::format(f, std::forward<Args>(args)...));
}

}  // namespace brickray
