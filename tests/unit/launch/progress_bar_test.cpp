// The run's progress on stdout (tools/launch progress_bar.h): a bar redrawn in place on a
// terminal, a line per tenth of the run otherwise, and the frames counted from stats files.
#include "metawall/launch/progress_bar.h"

#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "temp_dir.h"

namespace metawall::launch {
namespace {

TEST(ProgressBarTest, TerminalBarIsRedrawnWhenTheCountMoves) {
  ProgressBar bar(/*tty=*/true);
  EXPECT_EQ(bar.update(0, 120, 0.0), "\r  frames [" + std::string(40, '.') + "] 0/120  0.0 fps ");
  // Frame 0 is drawn again (the bar shows from the start), a count that did not move is not.
  EXPECT_FALSE(bar.update(0, 120, 0.5).empty());
  EXPECT_EQ(bar.update(30, 120, 2.0),
            "\r  frames [" + std::string(10, '#') + std::string(30, '.') + "] 30/120  15.0 fps ");
  EXPECT_EQ(bar.update(30, 120, 2.5), "");
  // The final bar is drawn whatever the count, and never past the end.
  EXPECT_EQ(bar.update(30, 120, 3.0, /*final=*/true),
            "\r  frames [" + std::string(10, '#') + std::string(30, '.') + "] 30/120  10.0 fps ");
  EXPECT_EQ(bar.update(500, 120, 4.0),
            "\r  frames [" + std::string(40, '#') + "] 120/120  30.0 fps ");
}

TEST(ProgressBarTest, LogGetsALinePerTenthOfTheRun) {
  ProgressBar bar(/*tty=*/false);
  EXPECT_EQ(bar.update(0, 100, 0.0), "  frames 0/100 (0.0 fps)\n");
  EXPECT_EQ(bar.update(5, 100, 1.0), "");
  EXPECT_EQ(bar.update(9, 100, 1.0, /*final=*/true), "");
  EXPECT_EQ(bar.update(10, 100, 2.0), "  frames 10/100 (5.0 fps)\n");
  EXPECT_EQ(bar.update(19, 100, 3.0), "");
  EXPECT_EQ(bar.update(35, 100, 7.0), "  frames 35/100 (5.0 fps)\n");
  EXPECT_EQ(bar.update(100, 100, 10.0), "  frames 100/100 (10.0 fps)\n");
}

TEST(ProgressBarTest, FramesPresentedAreTheMostLinesOfAnyStartsStatsFile) {
  metawall::testing::TempDir dir;
  const auto first = dir.path() / "compositor-0.jsonl";
  const auto restart = dir.path() / "compositor-0.restart1.jsonl";
  {
    std::ofstream(first) << "{}\n{}\n{}\n";
    std::ofstream(restart) << "{}\n{}\n{}\n{}\n{\"cut";  // a line still being written
  }
  EXPECT_EQ(framesPresented({first}), 3u);
  EXPECT_EQ(framesPresented({first, restart}), 4u);
  EXPECT_EQ(framesPresented({dir.path() / "missing.jsonl"}), 0u);
  EXPECT_EQ(framesPresented({}), 0u);
}

}  // namespace
}  // namespace metawall::launch
