// How many frames a gaze script drives (tools/launch gaze_script.h), and its refusals.
#include "metawall/launch/gaze_script.h"

#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "temp_dir.h"

namespace metawall::launch {
namespace {

constexpr const char* kHeader =
    "t_s,gaze_x,gaze_y,x_axis_x,x_axis_y,y_axis_x,y_axis_y,z_axis_x,z_axis_y,zoom\n";

std::filesystem::path write(const metawall::testing::TempDir& dir, const std::string& text) {
  const auto path = dir.path() / "gaze.csv";
  std::ofstream(path) << text;
  return path;
}

TEST(GazeScriptTest, RowsAreTheLinesAfterTheHeaderThatAreNotBlankOrComments) {
  metawall::testing::TempDir dir;
  const auto path = write(dir, std::string("# a comment before the header\n\n") + kHeader +
                                   "0,0.5,0.5,1,0,0,1,0,0,1\n"
                                   "   \t\r\n"
                                   "# a comment\n"
                                   "0.1,0.6,0.5,1,0,0,1,0,0,1\n"
                                   "0.2,0.7,0.5,1,0,0,1,0,0,1\n");
  auto rows = scriptRows(path);
  ASSERT_TRUE(rows.ok()) << rows.error().message();
  EXPECT_EQ(*rows, 3u);
}

TEST(GazeScriptTest, MissingFileHeaderOrRowsIsAnErrorNamingTheFile) {
  metawall::testing::TempDir dir;
  auto missing = scriptRows(dir.path() / "nope.csv");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().message().find("nope.csv: cannot open the gaze script"),
            std::string::npos);

  auto no_header = scriptRows(write(dir, "0,0.5,0.5,1,0,0,1,0,0,1\n"));
  ASSERT_FALSE(no_header.ok());
  EXPECT_NE(no_header.error().message().find("gaze.csv: the first line must be the CSV header"),
            std::string::npos);

  auto no_rows = scriptRows(write(dir, std::string(kHeader) + "# nothing\n\n"));
  ASSERT_FALSE(no_rows.ok());
  EXPECT_NE(no_rows.error().message().find("gaze.csv: the gaze script has no rows"),
            std::string::npos);
}

}  // namespace
}  // namespace metawall::launch
