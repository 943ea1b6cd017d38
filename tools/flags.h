#pragma once
/// The library names its settings by field (SettingError, Error hints); the CLI names them by
/// its flags. This is the one map between the two, for the CLI and the front ends built on its
/// options (the Python module).
#include <string>

#include "core/error.h"

namespace brickray::cli {

/// The flag that sets a library setting (SettingError::field) in subcommand `command`.
std::string flagOf(const std::string& command, const std::string& field);
/// An error's message with its hint's settings named by the command's flags.
std::string withFlags(const std::string& command, const Error& e);
/// Any exception's message as the CLI prints it (after "brickray: "): settings named by flags.
std::string messageOf(const std::string& command, const std::exception& e);

}  // namespace brickray::cli
