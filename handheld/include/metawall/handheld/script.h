// Gaze scripts (docs/ARCHITECTURE.md "Interfaces that stay stable", metawall-handheld --script):
// CSV with the header
//   t_s,gaze_x,gaze_y,x_axis_x,x_axis_y,y_axis_x,y_axis_y,z_axis_x,z_axis_y,zoom
// and one row per state: time in seconds from the start, gaze in normalized wall coordinates
// (origin top-left), the X, Y, Z axis vectors as the handheld shows them, the zoom.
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

struct ScriptRow {
  double t_s = 0;  // seconds from the start of the script
  HandheldState state;
};

// Parses a script. Rules: the first non-comment line is exactly the header (spaces around names
// allowed); then one row per line with exactly 10 numbers (decimal or exponent notation, spaces
// around them allowed); blank lines and lines starting with '#' are skipped; CRLF line ends are
// accepted. Every number is finite; t_s >= 0 and never decreases; gaze_x, gaze_y in [0, 1];
// zoom > 0. At least one row. Errors name the place and the field:
//   "orbit.csv:7:12: gaze_y: 1.5 is outside [0, 1]", "orbit.csv:3: expected 10 fields, got 9".
// `name` stands for the file in messages. Buttons are 0 (scripts do not press them).
core::Result<std::vector<ScriptRow>> parseScript(std::string_view text, std::string_view name);

// Reads and parses the script file `path`; errors as above, or "PATH: cannot open: ...".
core::Result<std::vector<ScriptRow>> loadScriptFile(const std::string& path);

// Writes rows in the format parseScript reads (the header, then one row per line, numbers with
// enough digits to read back the same doubles). For tools that generate scripts, and tests.
std::string formatScript(const std::vector<ScriptRow>& rows);

// A synthetic eye-tracker trace as a script: one row per sample, at its time, the gaze the
// tracker reported (clamped to the wall), the axes at rest and zoom 1. For `metawall-handheld
// trace` and the tests and benchmarks that play traces with --realtime.
std::vector<ScriptRow> scriptOfTrace(const wall::EyeTrace& trace);

}  // namespace metawall::handheld
