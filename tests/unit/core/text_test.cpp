#include "metawall/core/text.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <string_view>
#include <vector>

namespace metawall::core {
namespace {

using Words = std::vector<std::string_view>;

TEST(Text, TrimsTheGivenCharactersAtBothEnds) {
  EXPECT_EQ(trim(" \t a b \r\n\f\v"), "a b");
  EXPECT_EQ(trim("   "), "");
  EXPECT_EQ(trim(""), "");
  EXPECT_EQ(trim("\ra b\r\n", " \t\r"), "a b\r\n");
  EXPECT_EQ(trim("xxaxx", "x"), "a");
}

TEST(Text, SplitsWordsSkippingEmptyRuns) {
  EXPECT_EQ(splitWords("  a \tbc  d"), (Words{"a", "bc", "d"}));
  EXPECT_EQ(splitWords("a\nb"), (Words{"a", "b"}));
  EXPECT_EQ(splitWords("a\nb", " \t"), (Words{"a\nb"}));
  EXPECT_EQ(splitWords(" \t "), Words{});
  EXPECT_EQ(splitWords("x"), Words{"x"});
}

TEST(Text, LowersAsciiLettersOnly) {
  EXPECT_EQ(lowerAscii("SoLiD 12_Z\xc3\x89"), "solid 12_z\xc3\x89");
  EXPECT_EQ(lowerAscii(""), "");
}

TEST(Text, ParsesWholeIntegersInTheirTypesRange) {
  EXPECT_EQ(parseInt<int>("-12"), -12);
  EXPECT_EQ(parseInt<uint16_t>("65535"), 65535);
  EXPECT_FALSE(parseInt<uint16_t>("65536"));
  EXPECT_FALSE(parseInt<uint32_t>("-1"));
  EXPECT_FALSE(parseInt<int>(""));
  EXPECT_FALSE(parseInt<int>(" 1"));
  EXPECT_FALSE(parseInt<int>("1 "));
  EXPECT_FALSE(parseInt<int>("1x"));
  EXPECT_FALSE(parseInt<int>("+1"));
  EXPECT_EQ(parseInt<int>("+1", PlusSign::kAccepted), 1);
  EXPECT_FALSE(parseInt<int>("+", PlusSign::kAccepted));
  EXPECT_FALSE(parseInt<int>("+-1", PlusSign::kAccepted));
  EXPECT_FALSE(parseInt<int>("++1", PlusSign::kAccepted));
}

TEST(Text, ParsesWholeDoubles) {
  EXPECT_EQ(parseDouble("0.5"), 0.5);
  EXPECT_EQ(parseDouble("-2e3"), -2000.0);
  EXPECT_EQ(parseDouble("+0.25", PlusSign::kAccepted), 0.25);
  EXPECT_FALSE(parseDouble("+0.25"));
  EXPECT_FALSE(parseDouble("+-0.25", PlusSign::kAccepted));
  EXPECT_TRUE(std::isinf(*parseDouble("inf")));
  EXPECT_FALSE(parseDouble("1e999"));
  EXPECT_FALSE(parseDouble("0.5 "));
  EXPECT_FALSE(parseDouble(""));
  EXPECT_FALSE(parseDouble("0x10"));
}

TEST(Text, AppendHexBytesDecodesPairsAndNamesTheFirstBadOne) {
  std::vector<uint8_t> out = {7};
  EXPECT_EQ(appendHexBytes("00aBfF", out), std::string::npos);
  EXPECT_EQ(out, (std::vector<uint8_t>{7, 0x00, 0xab, 0xff}));
  out.clear();
  EXPECT_EQ(appendHexBytes("01x2", out), 2u);
  EXPECT_EQ(out, std::vector<uint8_t>{0x01});
}

TEST(Text, EditDistanceCountsInsertionsDeletionsSubstitutionsAndSwaps) {
  EXPECT_EQ(editDistance("", ""), 0u);
  EXPECT_EQ(editDistance("", "abc"), 3u);
  EXPECT_EQ(editDistance("abc", ""), 3u);
  EXPECT_EQ(editDistance("columns", "columns"), 0u);
  EXPECT_EQ(editDistance("colums", "columns"), 1u);    // deletion
  EXPECT_EQ(editDistance("columnss", "columns"), 1u);  // insertion
  EXPECT_EQ(editDistance("colunns", "columns"), 1u);   // substitution
  EXPECT_EQ(editDistance("cloumns", "columns"), 1u);   // adjacent swap
  EXPECT_EQ(editDistance("kitten", "sitting"), 3u);
  EXPECT_EQ(editDistance("ca", "abc"), 3u);  // optimal string alignment: no edit of a swapped pair
}

TEST(Text, ClosestMatchPicksTheNearestWithinTheBound) {
  const std::vector<std::string_view> fields = {"columns", "rows", "tile_width_px",
                                                "tile_height_px", "renderers"};
  EXPECT_EQ(closestMatch("colums", fields), "columns");
  EXPECT_EQ(closestMatch("rws", fields), "rows");
  EXPECT_EQ(closestMatch("tile_widht_px", fields), "tile_width_px");
  EXPECT_EQ(closestMatch("renderer", fields), "renderers");
  EXPECT_EQ(closestMatch("rows", fields), "rows");
  EXPECT_EQ(closestMatch("clmns", fields), "columns");
  EXPECT_FALSE(closestMatch("clmn", fields));  // 3 edits from "columns"
  EXPECT_EQ(closestMatch("clmn", fields, 3), "columns");
  EXPECT_FALSE(closestMatch("colour", fields));
  EXPECT_FALSE(closestMatch("", fields));
  EXPECT_FALSE(closestMatch("rows", {}));
  // The nearer candidate wins wherever it stands; of two as near, the first.
  EXPECT_EQ(closestMatch("tile_hight_px", fields), "tile_height_px");
  EXPECT_EQ(closestMatch("ab", {"xb", "ax", "ab"}), "ab");
  EXPECT_EQ(closestMatch("ab", {"xb", "ax"}), "xb");
}

}  // namespace
}  // namespace metawall::core
