#include "core/status.h"

#include <gtest/gtest.h>

#include <string>

namespace plumb {
namespace {

TEST(Result, HoldsAValueOrTheStatusThatSaysWhyNot) {
  Result<std::string> good = std::string("plumb");
  ASSERT_TRUE(good.ok());
  EXPECT_EQ(good.value(), "plumb");
  EXPECT_EQ(good->size(), 5u);
  Result<int> bad = Status(StatusCode::kSingular, "normal matrix rank 5 of 6");
  EXPECT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kSingular);
  // An OK status is not an error, nor a value: a bug, reported as internal.
  Result<int> odd = Status::Ok();
  EXPECT_FALSE(odd.ok());
  EXPECT_EQ(odd.status().code(), StatusCode::kInternal);
}

// Taking the value of an error is a programmer error: it stops with the status, every way the
// value can be reached.
TEST(ResultDeathTest, ValueOfAnErrorStopsWithItsMessage) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  const Result<int> bad = Status(StatusCode::kNotConverged, "fit: 50 iterations");
  const char* expected =
      "Result::value\\(\\) on an error \\(a bug: check ok\\(\\) first\\): not converged: fit: 50 "
      "iterations";
  EXPECT_DEATH((void)bad.value(), expected);
  EXPECT_DEATH(
      {
        Result<std::string> r = Status(StatusCode::kNotConverged, "fit: 50 iterations");
        (void)r->size();
      },
      expected);
  EXPECT_DEATH(
      {
        Result<std::string> r = Status(StatusCode::kNotConverged, "fit: 50 iterations");
        std::string s = std::move(r).value();
      },
      expected);
}

}  // namespace
}  // namespace plumb
