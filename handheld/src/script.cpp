#include "metawall/handheld/script.h"

#include <algorithm>

#include <array>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "metawall/core/text.h"

namespace metawall::handheld {

namespace {

constexpr size_t kFields = 10;
constexpr std::array<std::string_view, kFields> kNames{
    "t_s",      "gaze_x",   "gaze_y",   "x_axis_x", "x_axis_y",
    "y_axis_x", "y_axis_y", "z_axis_x", "z_axis_y", "zoom"};

struct Field {
  std::string_view text;  // trimmed
  size_t column;          // 1-based column of the trimmed text (of the field if it is empty)
};

// The white space around a line and its fields.
constexpr std::string_view kBlank = " \t";

// Splits one line at commas; columns count from 1.
std::vector<Field> splitFields(std::string_view line) {
  std::vector<Field> fields;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    const size_t stop = comma == std::string_view::npos ? line.size() : comma;
    const std::string_view text = core::trim(line.substr(start, stop - start), kBlank);
    const size_t at = text.empty() ? start : static_cast<size_t>(text.data() - line.data());
    fields.push_back({text, at + 1});
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return fields;
}

}  // namespace

core::Result<std::vector<ScriptRow>> parseScript(std::string_view text, std::string_view name) {
  std::vector<ScriptRow> rows;
  bool header_seen = false;
  size_t line_number = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    const size_t newline = text.find('\n', pos);
    std::string_view line = text.substr(
        pos, newline == std::string_view::npos ? std::string_view::npos : newline - pos);
    pos = newline == std::string_view::npos ? text.size() : newline + 1;
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    const std::string_view content = core::trim(line, kBlank);
    if (content.empty() || content.front() == '#') continue;

    const auto where = [&](size_t column) {
      return column > 0 ? fmt::format("{}:{}:{}", name, line_number, column)
                        : fmt::format("{}:{}", name, line_number);
    };
    const std::vector<Field> fields = splitFields(line);
    if (!header_seen) {
      bool matches = fields.size() == kFields;
      for (size_t i = 0; matches && i < kFields; ++i) matches = fields[i].text == kNames[i];
      if (!matches) {
        return core::Error(fmt::format("{}: expected the header '{}', got '{}'", where(0),
                                       kScriptHeader, content));
      }
      header_seen = true;
      continue;
    }
    if (fields.size() != kFields) {
      return core::Error(
          fmt::format("{}: expected {} fields, got {}", where(0), kFields, fields.size()));
    }
    std::array<double, kFields> v{};
    for (size_t i = 0; i < kFields; ++i) {
      const Field& f = fields[i];
      const char* first = f.text.data();
      const char* last = first + f.text.size();
      // from_chars takes no leading '+'; a script written by hand may have one.
      if (first != last && *first == '+') ++first;
      const auto [end, ec] = std::from_chars(first, last, v[i]);
      if (f.text.empty() || ec != std::errc() || end != last) {
        return core::Error(
            fmt::format("{}: {}: '{}' is not a number", where(f.column), kNames[i], f.text));
      }
      if (!std::isfinite(v[i])) {
        return core::Error(
            fmt::format("{}: {}: {} is not finite", where(f.column), kNames[i], f.text));
      }
    }
    const auto fail = [&](size_t i, std::string_view rule) {
      return core::Error(
          fmt::format("{}: {}: {} {}", where(fields[i].column), kNames[i], fields[i].text, rule));
    };
    if (v[0] < 0) return fail(0, "is negative");
    if (!rows.empty() && v[0] < rows.back().t_s) {
      return fail(0, fmt::format("is before the previous row's {}", rows.back().t_s));
    }
    if (v[1] < 0 || v[1] > 1) return fail(1, "is outside [0, 1]");
    if (v[2] < 0 || v[2] > 1) return fail(2, "is outside [0, 1]");
    if (!(v[9] > 0)) return fail(9, "must be > 0");

    ScriptRow row;
    row.t_s = v[0];
    row.state.gaze_x = v[1];
    row.state.gaze_y = v[2];
    row.state.axes = {{{v[3], v[4]}, {v[5], v[6]}, {v[7], v[8]}}};
    row.state.zoom = v[9];
    rows.push_back(row);
  }
  if (!header_seen) {
    return core::Error(
        fmt::format("{}: empty script: expected the header '{}'", name, kScriptHeader));
  }
  if (rows.empty()) return core::Error(fmt::format("{}: no rows after the header", name));
  return rows;
}

core::Result<std::vector<ScriptRow>> loadScriptFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return core::Error(fmt::format("{}: cannot open: {}", path, std::strerror(errno)));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return core::Error(fmt::format("{}: cannot read: {}", path, std::strerror(errno)));
  return parseScript(text.str(), path);
}

std::string formatScript(const std::vector<ScriptRow>& rows) {
  std::string out(kScriptHeader);
  out += '\n';
  for (const ScriptRow& r : rows) {
    const HandheldState& s = r.state;
    // {} prints the shortest text that reads back the same double.
    out += fmt::format("{},{},{},{},{},{},{},{},{},{}\n", r.t_s, s.gaze_x, s.gaze_y, s.axes[0].x,
                       s.axes[0].y, s.axes[1].x, s.axes[1].y, s.axes[2].x, s.axes[2].y, s.zoom);
  }
  return out;
}

std::vector<ScriptRow> scriptOfTrace(const wall::EyeTrace& trace) {
  std::vector<ScriptRow> rows;
  rows.reserve(trace.samples.size());
  for (const wall::EyeTraceSample& s : trace.samples) {
    ScriptRow row;
    row.t_s = s.t_s;
    row.state.gaze_x = std::clamp(s.gaze.x, 0.0, 1.0);
    row.state.gaze_y = std::clamp(s.gaze.y, 0.0, 1.0);
    rows.push_back(row);
  }
  return rows;
}

}  // namespace metawall::handheld
