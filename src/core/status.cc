#include "core/status.h"

namespace plumb {

const char* status_code_name(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return "ok";
    case StatusCode::kInvalidInput:
      return "invalid input";
    case StatusCode::kInsufficientData:
      return "insufficient data";
    case StatusCode::kNotConverged:
      return "not converged";
    case StatusCode::kSingular:
      return "singular";
    case StatusCode::kUnavailable:
      return "unavailable";
    case StatusCode::kInternal:
      return "internal error";
  }
  return "unknown";
}

namespace internal {

void die_value_of_error(const Status& status) {
  std::fprintf(stderr, "plumb: Result::value() on an error (a bug: check ok() first): %s: %s\n",
               status_code_name(status.code()), status.message().c_str());
  std::abort();
}

}  // namespace internal

}  // namespace plumb
