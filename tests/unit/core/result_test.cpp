#include "metawall/core/result.h"

#include <gtest/gtest.h>

#include <memory>

namespace metawall::core {
namespace {

Result<int> half(int v) {
  if (v % 2 != 0) return Error("odd");
  return v / 2;
}

TEST(Result, CarriesValueOrError) {
  auto ok = half(4);
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(*ok, 2);
  auto bad = half(3);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().message(), "odd");
}

TEST(Result, ErrorGainsContextAsItRises) {
  const Error e = Error("tile_width_px must be > 0").context("wall.textproto:12:3").context("prep");
  EXPECT_EQ(e.message(), "prep: wall.textproto:12:3: tile_width_px must be > 0");
}

TEST(Result, HoldsMoveOnlyValues) {
  Result<std::unique_ptr<int>> r = std::make_unique<int>(7);
  ASSERT_TRUE(r);
  std::unique_ptr<int> p = std::move(r).value();
  EXPECT_EQ(*p, 7);
}

TEST(Result, StatusDefaultsToOk) {
  Status s;
  EXPECT_TRUE(s.ok());
  Status bad = Error("no");
  EXPECT_FALSE(bad.ok());
}

}  // namespace
}  // namespace metawall::core
