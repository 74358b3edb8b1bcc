#include "metawall/handheld/script.h"

#include <gtest/gtest.h>

#include <string>

#include "metawall/handheld/orbit.h"
#include "temp_dir.h"

namespace metawall::handheld {
namespace {

const std::string kHeader = std::string(kScriptHeader) + "\n";

std::string errorOf(std::string_view text) {
  auto rows = parseScript(text, "gaze.csv");
  return rows ? std::string("(parsed)") : rows.error().message();
}

TEST(Script, ParsesRowsInOrder) {
  auto rows = parseScript(kHeader +
                              "0,0.5,0.5,1,0,0,1,0,0,1\n"
                              "0.25, 0.1 ,0.9,0.7,-0.7,0.7,0.7,0,0,2.5e0\n",
                          "gaze.csv");
  ASSERT_TRUE(rows) << rows.error().message();
  ASSERT_EQ(rows->size(), 2u);
  EXPECT_EQ((*rows)[0].t_s, 0.0);
  EXPECT_EQ((*rows)[0].state, HandheldState{});
  const ScriptRow& r = (*rows)[1];
  EXPECT_EQ(r.t_s, 0.25);
  EXPECT_EQ(r.state.gaze_x, 0.1);
  EXPECT_EQ(r.state.gaze_y, 0.9);
  EXPECT_EQ(r.state.axes[0].x, 0.7);
  EXPECT_EQ(r.state.axes[0].y, -0.7);
  EXPECT_EQ(r.state.axes[1].y, 0.7);
  EXPECT_EQ(r.state.zoom, 2.5);
}

TEST(Script, SkipsCommentsBlankLinesAndCarriageReturns) {
  auto rows = parseScript("# made by hand\r\n\r\n" + std::string(kScriptHeader) +
                              "\r\n# first\r\n0,0,1,1,0,0,1,0,0,1\r\n\n",
                          "gaze.csv");
  ASSERT_TRUE(rows) << rows.error().message();
  EXPECT_EQ(rows->size(), 1u);
}

TEST(Script, RoundTripsThroughFormatScript) {
  std::vector<ScriptRow> rows;
  for (int f = 0; f < 50; ++f) rows.push_back({f / 60.0, orbitState(f)});
  auto parsed = parseScript(formatScript(rows), "orbit.csv");
  ASSERT_TRUE(parsed) << parsed.error().message();
  ASSERT_EQ(parsed->size(), rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ((*parsed)[i].t_s, rows[i].t_s);
    EXPECT_EQ((*parsed)[i].state, rows[i].state);
  }
}

TEST(Script, RejectsAMissingOrWrongHeader) {
  EXPECT_EQ(errorOf(""),
            "gaze.csv: empty script: expected the header '" + std::string(kScriptHeader) + "'");
  EXPECT_EQ(errorOf("0,0.5,0.5,1,0,0,1,0,0,1\n"), "gaze.csv:1: expected the header '" +
                                                      std::string(kScriptHeader) +
                                                      "', got '0,0.5,0.5,1,0,0,1,0,0,1'");
  EXPECT_NE(
      errorOf("t_s,gaze_y,gaze_x,x_axis_x,x_axis_y,y_axis_x,y_axis_y,z_axis_x,z_axis_y,zoom\n")
          .find("gaze.csv:1: expected the header"),
      std::string::npos);
}

TEST(Script, RejectsAScriptWithoutRows) {
  EXPECT_EQ(errorOf(kHeader + "# nothing\n"), "gaze.csv: no rows after the header");
}

TEST(Script, RejectsAWrongNumberOfFields) {
  EXPECT_EQ(errorOf(kHeader + "0,0.5,0.5,1,0,0,1,0,0\n"), "gaze.csv:2: expected 10 fields, got 9");
  EXPECT_EQ(errorOf(kHeader + "0,0.5,0.5,1,0,0,1,0,0,1,7\n"),
            "gaze.csv:2: expected 10 fields, got 11");
}

TEST(Script, NamesLineColumnAndFieldOfABadNumber) {
  EXPECT_EQ(errorOf(kHeader + "0,0.5,0.5,1,0,0,1,0,0,1\n0.1,0.5,abc,1,0,0,1,0,0,1\n"),
            "gaze.csv:3:9: gaze_y: 'abc' is not a number");
  EXPECT_EQ(errorOf(kHeader + "0,0.5,0.5,1,0,0,1,0,0,\n"),
            "gaze.csv:2:23: zoom: '' is not a number");
  EXPECT_EQ(errorOf(kHeader + "0,0.5,0.5,1x,0,0,1,0,0,1\n"),
            "gaze.csv:2:11: x_axis_x: '1x' is not a number");
  EXPECT_EQ(errorOf(kHeader + "0,0.5,0.5,1,0,0,1,nan,0,1\n"),
            "gaze.csv:2:19: z_axis_x: nan is not finite");
  EXPECT_EQ(errorOf(kHeader + "0,0.5,0.5,1,inf,0,1,0,0,1\n"),
            "gaze.csv:2:13: x_axis_y: inf is not finite");
}

TEST(Script, RejectsValuesOutsideTheirRange) {
  EXPECT_EQ(errorOf(kHeader + "0,1.5,0.5,1,0,0,1,0,0,1\n"),
            "gaze.csv:2:3: gaze_x: 1.5 is outside [0, 1]");
  EXPECT_EQ(errorOf(kHeader + "0,0.5,-0.01,1,0,0,1,0,0,1\n"),
            "gaze.csv:2:7: gaze_y: -0.01 is outside [0, 1]");
  EXPECT_EQ(errorOf(kHeader + "0,0.5,0.5,1,0,0,1,0,0,0\n"), "gaze.csv:2:23: zoom: 0 must be > 0");
  EXPECT_EQ(errorOf(kHeader + "-1,0.5,0.5,1,0,0,1,0,0,1\n"), "gaze.csv:2:1: t_s: -1 is negative");
  EXPECT_EQ(errorOf(kHeader + "1,0.5,0.5,1,0,0,1,0,0,1\n0.5,0.5,0.5,1,0,0,1,0,0,1\n"),
            "gaze.csv:3:1: t_s: 0.5 is before the previous row's 1");
}

TEST(Script, LoadsAFileAndNamesAMissingOne) {
  testing::TempDir dir;
  const std::string path = testing::writeFile(dir.file("s.csv"), kHeader + "0,0,0,1,0,0,1,0,0,1\n");
  auto rows = loadScriptFile(path);
  ASSERT_TRUE(rows) << rows.error().message();
  EXPECT_EQ(rows->size(), 1u);
  auto missing = loadScriptFile(dir.file("none.csv"));
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().message(),
            dir.file("none.csv") + ": cannot open: No such file or directory");
  testing::writeFile(dir.file("bad.csv"), kHeader + "0,0,0,1,0,0,1,0,0\n");
  auto bad = loadScriptFile(dir.file("bad.csv"));
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().message(), dir.file("bad.csv") + ":2: expected 10 fields, got 9");
}

const std::string kViewerHeader = std::string(kScriptHeader) + ",viewer\n";

TEST(Script, ParsesAViewerColumnAndKeepsEachViewersTimeOrder) {
  // The viewers' rows interleave; time runs on within each viewer's, not across them.
  auto rows = parseScript(std::string(kScriptHeader) +
                              " , viewer \n"
                              "0,0.1,0.1,1,0,0,1,0,0,1,0\n"
                              "0.5,0.9,0.9,1,0,0,1,0,0,1, 1\n"
                              "0.25,0.2,0.2,1,0,0,1,0,0,1,0\n"
                              "0,0.8,0.8,1,0,0,1,0,0,2,+2\n"
                              "1,0.85,0.85,1,0,0,1,0,0,1,1\n",
                          "three.csv");
  ASSERT_TRUE(rows) << rows.error().message();
  ASSERT_EQ(rows->size(), 5u);
  EXPECT_EQ((*rows)[0].viewer, 0);
  EXPECT_EQ((*rows)[1].viewer, 1);
  EXPECT_EQ((*rows)[1].state.gaze_x, 0.9);
  EXPECT_EQ((*rows)[3].viewer, 2);
  EXPECT_EQ((*rows)[3].state.zoom, 2.0);
  EXPECT_EQ(scriptViewers(*rows), 3);

  const auto zero = rowsOfViewer(*rows, 0);
  ASSERT_EQ(zero.size(), 2u);
  EXPECT_EQ(zero[0].t_s, 0.0);
  EXPECT_EQ(zero[1].t_s, 0.25);
  const auto one = rowsOfViewer(*rows, 1);
  ASSERT_EQ(one.size(), 2u);
  EXPECT_EQ(one[0].t_s, 0.5);
  EXPECT_EQ(one[1].state.gaze_x, 0.85);
  EXPECT_EQ(rowsOfViewer(*rows, 2).size(), 1u);
  EXPECT_TRUE(rowsOfViewer(*rows, 3).empty());
}

TEST(Script, WithoutTheViewerColumnEveryRowIsViewerZero) {
  auto rows = parseScript(kHeader + "0,0.5,0.5,1,0,0,1,0,0,1\n1,0.5,0.5,1,0,0,1,0,0,1\n", "g.csv");
  ASSERT_TRUE(rows) << rows.error().message();
  for (const ScriptRow& r : *rows) EXPECT_EQ(r.viewer, 0);
  EXPECT_EQ(scriptViewers(*rows), 1);
  EXPECT_EQ(rowsOfViewer(*rows, 0).size(), 2u);
  EXPECT_EQ(scriptViewers({}), 1);
  // The column with every row viewer 0 is a one-viewer script too.
  auto zeros = parseScript(kViewerHeader + "0,0.5,0.5,1,0,0,1,0,0,1,0\n", "g.csv");
  ASSERT_TRUE(zeros) << zeros.error().message();
  EXPECT_EQ(scriptViewers(*zeros), 1);
}

TEST(Script, NamesLineColumnAndFieldOfABadViewer) {
  EXPECT_EQ(errorOf(kViewerHeader + "0,0.5,0.5,1,0,0,1,0,0,1,4\n"),
            "gaze.csv:2:25: viewer: 4 is outside 0..3");
  EXPECT_EQ(errorOf(kViewerHeader + "0,0.5,0.5,1,0,0,1,0,0,1,-1\n"),
            "gaze.csv:2:25: viewer: -1 is outside 0..3");
  EXPECT_EQ(errorOf(kViewerHeader + "0,0.5,0.5,1,0,0,1,0,0,1,99999999999999999999\n"),
            "gaze.csv:2:25: viewer: 99999999999999999999 is outside 0..3");
  EXPECT_EQ(errorOf(kViewerHeader + "0,0.5,0.5,1,0,0,1,0,0,1,1.5\n"),
            "gaze.csv:2:25: viewer: '1.5' is not an integer");
  EXPECT_EQ(errorOf(kViewerHeader + "0,0.5,0.5,1,0,0,1,0,0,1,\n"),
            "gaze.csv:2:25: viewer: '' is not an integer");
  EXPECT_EQ(errorOf(kViewerHeader + "0,0.5,0.5,1,0,0,1,0,0,1, one\n"),
            "gaze.csv:2:26: viewer: 'one' is not an integer");
}

TEST(Script, AViewerColumnNeedsElevenFieldsAndGaplessViewers) {
  EXPECT_EQ(errorOf(kViewerHeader + "0,0.5,0.5,1,0,0,1,0,0,1\n"),
            "gaze.csv:2: expected 11 fields, got 10");
  // Without the column in the header, an 11th field is still one too many.
  EXPECT_EQ(errorOf(kHeader + "0,0.5,0.5,1,0,0,1,0,0,1,1\n"),
            "gaze.csv:2: expected 10 fields, got 11");
  EXPECT_NE(errorOf(std::string(kScriptHeader) + ",viewers\n").find("expected the header"),
            std::string::npos);
  EXPECT_EQ(errorOf(kViewerHeader + "0,0.5,0.5,1,0,0,1,0,0,1,0\n0,0.5,0.5,1,0,0,1,0,0,1,2\n"),
            "gaze.csv: viewer 1 has no rows (viewer 2 has)");
  EXPECT_EQ(errorOf(kViewerHeader + "0,0.5,0.5,1,0,0,1,0,0,1,1\n"),
            "gaze.csv: viewer 0 has no rows (viewer 1 has)");
}

TEST(Script, TimeRunsOnWithinEachViewer) {
  EXPECT_EQ(errorOf(kViewerHeader + "1,0.5,0.5,1,0,0,1,0,0,1,0\n"
                                    "0,0.5,0.5,1,0,0,1,0,0,1,1\n"
                                    "2,0.5,0.5,1,0,0,1,0,0,1,1\n"
                                    "0.5,0.5,0.5,1,0,0,1,0,0,1,0\n"),
            "gaze.csv:5:1: t_s: 0.5 is before viewer 0's previous row's 1");
  EXPECT_EQ(errorOf(kViewerHeader + "0,0.5,0.5,1,0,0,1,0,0,1,0\n"
                                    "2,0.5,0.5,1,0,0,1,0,0,1,1\n"
                                    "1.5,0.5,0.5,1,0,0,1,0,0,1,1\n"),
            "gaze.csv:4:1: t_s: 1.5 is before viewer 1's previous row's 2");
}

TEST(Script, FormatScriptWritesTheViewerColumnOnlyWhenNeeded) {
  std::vector<ScriptRow> one;
  for (int f = 0; f < 3; ++f) one.push_back({f / 60.0, orbitState(f)});
  const std::string text = formatScript(one);
  EXPECT_EQ(text.substr(0, text.find('\n')), kScriptHeader);

  std::vector<ScriptRow> rows;
  for (int f = 0; f < 20; ++f) rows.push_back({f / 30.0, orbitState(f), f % 3});
  const std::string several = formatScript(rows);
  EXPECT_EQ(several.substr(0, several.find('\n')), std::string(kScriptHeader) + ",viewer");
  auto parsed = parseScript(several, "several.csv");
  ASSERT_TRUE(parsed) << parsed.error().message();
  ASSERT_EQ(parsed->size(), rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ((*parsed)[i].t_s, rows[i].t_s);
    EXPECT_EQ((*parsed)[i].state, rows[i].state);
    EXPECT_EQ((*parsed)[i].viewer, rows[i].viewer);
  }
  EXPECT_EQ(scriptViewers(*parsed), 3);
  EXPECT_EQ(rowsOfViewer(*parsed, 1).size(), 7u);
}

}  // namespace
}  // namespace metawall::handheld
