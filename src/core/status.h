// Status and Result: how plumb's libraries report run-time failure.
//
// A fit that does not converge, a singular system, too few points, or bad input is a returned
// Status, never an exception thrown through the math. Programmer errors (a violated
// precondition) are PLUMB_CHECK failures that stop the program.
//
//   Result<Calibration> r = fit(points);
//   if (!r.ok()) return r.status();      // message says what and where
//   use(r.value());
//
// value() (and -> ) on a Result that holds an error is a programmer error: it prints the
// Status to stderr and aborts, like a failed PLUMB_CHECK.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <utility>

namespace plumb {

enum class StatusCode {
  kOk,
  kInvalidInput,      // malformed, out of range, NaN
  kInsufficientData,  // too few points or coverage too poor for the model
  kNotConverged,      // an iteration hit its limit
  kSingular,          // a normal matrix without full rank where full rank is needed
  kUnavailable,       // a peer (node, bridge, file) did not answer
  kInternal,
};

const char* status_code_name(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}
  static Status Ok() { return {}; }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

namespace internal {
// Prints "Result::value() on an error: <code>: <message>" to stderr and aborts.
[[noreturn]] void die_value_of_error(const Status& status);
}  // namespace internal

// A value or the Status that says why there is none.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design
  Result(Status status) : status_(std::move(status)) {
    if (status_.ok()) status_ = Status(StatusCode::kInternal, "Result built from an OK status");
  }

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }
  const T& value() const& { return checked(); }
  T& value() & { return checked(); }
  T&& value() && { return std::move(checked()); }
  const T* operator->() const { return &checked(); }
  T* operator->() { return &checked(); }

 private:
  const T& checked() const {
    if (!value_) internal::die_value_of_error(status_);
    return *value_;
  }
  T& checked() {
    if (!value_) internal::die_value_of_error(status_);
    return *value_;
  }

  std::optional<T> value_;
  Status status_;
};

}  // namespace plumb

// Stops the program on a violated precondition: a bug, not bad input.
#define PLUMB_CHECK(cond)                                                           \
  do {                                                                              \
    if (!(cond)) {                                                                  \
      std::fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #cond); \
      std::abort();                                                                 \
    }                                                                               \
  } while (0)
