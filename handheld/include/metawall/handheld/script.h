// Gaze scripts (docs/ARCHITECTURE.md "Interfaces that stay stable", metawall-handheld --script):
// CSV with the header
//   t_s,gaze_x,gaze_y,x_axis_x,x_axis_y,y_axis_x,y_axis_y,z_axis_x,z_axis_y,zoom
// and one row per state: time in seconds from the start, gaze in normalized wall coordinates
// (origin top-left), the X, Y, Z axis vectors as the handheld shows them, the zoom. A script for
// several viewers at one wall (WallFile.max_viewers) adds the column `viewer` at the end of the
// header and of every row: the viewer (0..kMaxScriptViewers - 1) whose handheld plays the row.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/handheld/handheld_state.h"
#include "metawall/wall/gaze_trace.h"

namespace metawall::handheld {

inline constexpr std::string_view kScriptHeader =
    "t_s,gaze_x,gaze_y,x_axis_x,x_axis_y,y_axis_x,y_axis_y,z_axis_x,z_axis_y,zoom";

// The most viewers one script holds (wall::kMaxViewers, WallFile.max_viewers).
inline constexpr int kMaxScriptViewers = 4;

struct ScriptRow {
  double t_s = 0;  // seconds from the start of the script
  HandheldState state;
  int viewer = 0;  // whose row it is: 0 in a script without the viewer column
};

// Parses a script. Rules: the first non-comment line is exactly the header, or the header and
// ",viewer" (spaces around names allowed); then one row per line with exactly 10 numbers
// (decimal or exponent notation, spaces around them allowed), and with the viewer column an 11th
// field, an integer in 0..kMaxScriptViewers - 1; blank lines and lines starting with '#' are
// skipped; CRLF line ends are accepted. Every number is finite; t_s >= 0 and never decreases
// within one viewer's rows (viewers' rows may interleave in any order); gaze_x, gaze_y in
// [0, 1]; zoom > 0. At least one row, and every viewer below the largest one named has a row.
// Without the viewer column every row is viewer 0. Errors name the place and the field:
//   "orbit.csv:7:12: gaze_y: 1.5 is outside [0, 1]", "orbit.csv:3: expected 10 fields, got 9",
//   "two.csv:4:31: viewer: 4 is outside 0..3", "two.csv: viewer 1 has no rows (viewer 2 has)".
// `name` stands for the file in messages. Buttons are 0 (scripts do not press them).
core::Result<std::vector<ScriptRow>> parseScript(std::string_view text, std::string_view name);

// Reads and parses the script file `path`; errors as above, or "PATH: cannot open: ...".
core::Result<std::vector<ScriptRow>> loadScriptFile(const std::string& path);

// Writes rows in the format parseScript reads (the header, then one row per line, numbers with
// enough digits to read back the same doubles), in their order; the viewer column only when some
// row's viewer is not 0, so a one-viewer script reads as before. For tools that generate scripts,
// and tests.
std::string formatScript(const std::vector<ScriptRow>& rows);

// The viewers a script plays: 1 + the largest row's viewer (1 for no rows).
int scriptViewers(const std::vector<ScriptRow>& rows);

// Viewer `viewer`'s rows, in script order: what that viewer's handheld plays (frame-locked, its
// k-th row drives frame k + 1, as a one-viewer script's does). Empty when it has none.
std::vector<ScriptRow> rowsOfViewer(const std::vector<ScriptRow>& rows, int viewer);

// A synthetic eye-tracker trace as a script: one row per sample, at its time, the gaze the
// tracker reported (clamped to the wall), the axes at rest and zoom 1. For `metawall-handheld
// trace` and the tests and benchmarks that play traces with --realtime.
std::vector<ScriptRow> scriptOfTrace(const wall::EyeTrace& trace);

}  // namespace metawall::handheld
