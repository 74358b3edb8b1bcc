// The pure part of a run's outputs (tools/launch run_outputs.h): which frames an interrupted run
// finished, from stats.json's frames.
#include "metawall/launch/run_outputs.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

namespace metawall::launch {
namespace {

using nlohmann::json;

TEST(RunOutputsTest, AnInterruptedRunHasTheFramesEveryCompositorReported) {
  const json merged = {{"frames", json::array({
                                      {{"number", 1}, {"compositors", 3}},
                                      {{"number", 2}, {"compositors", 3}},
                                      {{"number", 4}, {"compositors", 3}},  // 3 was not presented
                                      {{"number", 5}, {"compositors", 2}},  // still under way
                                      {{"number", 6}, {"compositors", 1}},
                                  })}};
  EXPECT_EQ(framesEveryCompositorReported(merged, 3), (std::vector<uint64_t>{1, 2, 4}));
  EXPECT_EQ(framesEveryCompositorReported(merged, 2), (std::vector<uint64_t>{1, 2, 4, 5}));
  EXPECT_EQ(framesEveryCompositorReported(merged, 1), (std::vector<uint64_t>{1, 2, 4, 5, 6}));
}

TEST(RunOutputsTest, NoFramesOrMalformedOnesGiveNone) {
  EXPECT_TRUE(framesEveryCompositorReported(json::object(), 3).empty());
  EXPECT_TRUE(framesEveryCompositorReported({{"frames", json::array()}}, 3).empty());
  EXPECT_TRUE(framesEveryCompositorReported({{"frames", "none"}}, 3).empty());
  const json odd = {{"frames", json::array({{{"compositors", 3}},
                                            {{"number", -1}, {"compositors", 3}},
                                            {{"number", 7}, {"compositors", "3"}},
                                            {{"number", 8}, {"compositors", 3}}})}};
  EXPECT_EQ(framesEveryCompositorReported(odd, 3), (std::vector<uint64_t>{8}));
}

}  // namespace
}  // namespace metawall::launch
