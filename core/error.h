#pragma once
/// Typed exceptions thrown by ingest and file I/O. Library code never exits or aborts on bad
/// input: it throws one of these, with a message that names the operation, the file and the
/// values involved, e.g. "read brick (level 2, morton 0x1f3) from 'head.brk': got 812 bytes,
/// expected 39304". Tools catch them at main and print the message on one line.
#include <fmt/format.h>

#include <stdexcept>
#include <string>
#include <vector>

namespace brickray {

/// Base of every brickray exception.
class Error : public std::runtime_error {
  public:
    explicit Error(const std::string& message) : std::runtime_error(message), mMessage(message) {}
    /// A message with a way out through settings named by their fields (e.g. {"allowUneven"},
    /// "to accept"): what() reads message + " (allowUneven to accept)"; a front end names the
    /// settings its own way (the CLI: by its flags, see hintFields).
    Error(const std::string& message, std::vector<std::string> hintFields, std::string hintWhy)
        : std::runtime_error(withHint(message, hintFields, hintWhy)),
          mMessage(message),
          mHintFields(std::move(hintFields)),
          mHintWhy(std::move(hintWhy)) {}
    /// The message without the hint.
    const std::string& message() const { return mMessage; }
    const std::vector<std::string>& hintFields() const { return mHintFields; }
    const std::string& hintWhy() const { return mHintWhy; }
    /// message + " (a and b why)".
    static std::string withHint(const std::string& message, const std::vector<std::string>& fields,
                                const std::string& why) {
        if (fields.empty()) return message;
        std::string h;
        for (size_t i = 0; i < fields.size(); ++i) h += (i ? " and " : "") + fields[i];
        return message + " (" + h + (why.empty() ? "" : " " + why) + ")";
    }

  private:
    std::string mMessage;
    std::vector<std::string> mHintFields;
    std::string mHintWhy;
};

/// An operating-system I/O call failed (open, read, write, fsync, rename, full disk).
class IoError : public Error {
  public:
    using Error::Error;
};

/// A file's contents are malformed, truncated, inconsistent or of an unsupported kind.
class FormatError : public Error {
  public:
    using Error::Error;
};

/// A caller passed an invalid argument or option value (maps to exit code 2 in tools).
class UsageError : public Error {
  public:
    using Error::Error;
};

/// An invalid value of one named setting: `field` is its name in the library's settings
/// (e.g. "lodBias" of RenderSettings' camera, "gpuBudgetBytes" of PagerOptions), `detail` the
/// rest of the message (" must be >= 0", " 1 MiB is too small: ..."). what() reads field +
/// detail, then " (see <see>)" where another setting is the way out; a front end names the
/// settings its own way (the CLI: by its flags).
class SettingError : public UsageError {
  public:
    SettingError(std::string field, std::string detail, std::string see = "")
        : UsageError(field + detail + (see.empty() ? "" : " (see " + see + ")")),
          mField(std::move(field)),
          mDetail(std::move(detail)),
          mSee(std::move(see)) {}
    const std::string& field() const { return mField; }
    const std::string& detail() const { return mDetail; }
    const std::string& see() const { return mSee; }

  private:
    std::string mField, mDetail, mSee;
};

/// Throws an IoError naming the operation, the path and errno's text.
[[noreturn]] void throwErrno(const std::string& operation, const std::string& path, int errnum);

}  // namespace brickray

/// Invariant check that prints both operands, as pbrt's CHECK_EQ does. Throws std::logic_error
/// (a bug, not bad input).
#define BRICKRAY_CHECK(cond)                                                        \
    do {                                                                            \
        if (!(cond))                                                                \
            throw std::logic_error(                                                 \
                fmt::format("{}:{}: check failed: {}", __FILE__, __LINE__, #cond)); \
    } while (0)
#define BRICKRAY_CHECK_OP(a, b, op)                                                             \
    do {                                                                                        \
        auto&& brickrayA_ = (a);                                                                \
        auto&& brickrayB_ = (b);                                                                \
        if (!(brickrayA_ op brickrayB_))                                                        \
            throw std::logic_error(fmt::format("{}:{}: check failed: {} " #op " {} ({} vs {})", \
                                               __FILE__, __LINE__, #a, #b, brickrayA_,          \
                                               brickrayB_));                                    \
    } while (0)
#define BRICKRAY_CHECK_EQ(a, b) BRICKRAY_CHECK_OP(a, b, ==)
#define BRICKRAY_CHECK_LE(a, b) BRICKRAY_CHECK_OP(a, b, <=)
#define BRICKRAY_CHECK_LT(a, b) BRICKRAY_CHECK_OP(a, b, <)
