#pragma once
/// Result<T>: a value or an error (code + message), for hot paths in paging and render that
/// must not throw (g++ 12 has no std::expected). In the manner of vk-bootstrap's Result.
#include <string>
#include <utility>
#include <variant>

namespace brickray {

enum class ErrorCode {
    Ok = 0,
    NotFound,    ///< no such brick (background)
    Corrupt,     ///< checksum or decode failure; the brick is treated as missing
    Io,          ///< read failed
    OverBudget,  ///< no room under the budget (everything resident is pinned)
    Cancelled,   ///< the request became stale and was dropped
    Internal,
};
const char* errorCodeName(ErrorCode c);

struct ResultError {
    ErrorCode code = ErrorCode::Internal;
    std::string message;
};

template <typename T>
class Result {
  public:
    Result(T value) : mData(std::move(value)) {}
    Result(ResultError error) : mData(std::move(error)) {}
    static Result failure(ErrorCode code, std::string message) {
        return Result(ResultError{code, std::move(message)});
    }
    bool ok() const { return std::holds_alternative<T>(mData); }
    explicit operator bool() const { return ok(); }
    T& value() { return std::get<T>(mData); }
    const T& value() const { return std::get<T>(mData); }
    const ResultError& error() const { return std::get<ResultError>(mData); }
    ErrorCode code() const { return ok() ? ErrorCode::Ok : error().code; }

  private:
    std::variant<T, ResultError> mData;
};

}  // namespace brickray
