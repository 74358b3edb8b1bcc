#include "metawall/handheld/script.h"

#include <algorithm>

#include <array>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <optional>
#include <sstream>

#include <fmt/format.h>

#include "metawall/core/text.h"

namespace metawall::handheld {

namespace {

constexpr size_t kFields = 10;
constexpr std::array<std::string_view, kFields> kNames{
    "t_s",      "gaze_x",   "gaze_y",   "x_axis_x", "x_axis_y",
    "y_axis_x", "y_axis_y", "z_axis_x", "z_axis_y", "zoom"};
// The optional 11th column: whose row it is.
constexpr std::string_view kViewerName = "viewer";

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
  bool with_viewer = false;  // the header has the viewer column
  // Each viewer's latest t_s so far (nullopt: no row yet).
  std::array<std::optional<double>, kMaxScriptViewers> last_t_s{};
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
      // The header, optionally followed by the viewer column.
      with_viewer = fields.size() == kFields + 1 && fields[kFields].text == kViewerName;
      bool matches = fields.size() == kFields || with_viewer;
      for (size_t i = 0; matches && i < kFields; ++i) matches = fields[i].text == kNames[i];
      if (!matches) {
        return core::Error(fmt::format("{}: expected the header '{}', got '{}'", where(0),
                                       kScriptHeader, content));
      }
      header_seen = true;
      continue;
    }
    const size_t expected_fields = with_viewer ? kFields + 1 : kFields;
    if (fields.size() != expected_fields) {
      return core::Error(
          fmt::format("{}: expected {} fields, got {}", where(0), expected_fields, fields.size()));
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
    int viewer = 0;
    if (with_viewer) {
      const Field& f = fields[kFields];
      const char* first = f.text.data();
      const char* last = first + f.text.size();
      if (first != last && *first == '+') ++first;
      const auto [end, ec] = std::from_chars(first, last, viewer);
      if (f.text.empty() || (ec != std::errc() && ec != std::errc::result_out_of_range) ||
          end != last) {
        return core::Error(
            fmt::format("{}: {}: '{}' is not an integer", where(f.column), kViewerName, f.text));
      }
      if (ec == std::errc::result_out_of_range || viewer < 0 || viewer >= kMaxScriptViewers) {
        return core::Error(fmt::format("{}: {}: {} is outside 0..{}", where(f.column), kViewerName,
                                       f.text, kMaxScriptViewers - 1));
      }
    }
    const auto fail = [&](size_t i, std::string_view rule) {
      return core::Error(
          fmt::format("{}: {}: {} {}", where(fields[i].column), kNames[i], fields[i].text, rule));
    };
    if (v[0] < 0) return fail(0, "is negative");
    // Time runs on within each viewer's rows; the viewers' rows may interleave.
    const std::optional<double>& previous = last_t_s[static_cast<size_t>(viewer)];
    if (previous && v[0] < *previous) {
      return fail(0, with_viewer
                         ? fmt::format("is before viewer {}'s previous row's {}", viewer, *previous)
                         : fmt::format("is before the previous row's {}", *previous));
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
    row.viewer = viewer;
    last_t_s[static_cast<size_t>(viewer)] = row.t_s;
    rows.push_back(row);
  }
  if (!header_seen) {
    return core::Error(
        fmt::format("{}: empty script: expected the header '{}'", name, kScriptHeader));
  }
  if (rows.empty()) return core::Error(fmt::format("{}: no rows after the header", name));
  // Viewers are numbered without gaps, so that a script's viewers are 0..scriptViewers - 1 and
  // each has a handheld to play.
  const int viewers = scriptViewers(rows);
  for (int v = 0; v < viewers; ++v) {
    if (!last_t_s[static_cast<size_t>(v)]) {
      return core::Error(
          fmt::format("{}: viewer {} has no rows (viewer {} has)", name, v, viewers - 1));
    }
  }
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
  // A one-viewer script keeps today's format, which every older reader takes.
  const bool with_viewer =
      std::any_of(rows.begin(), rows.end(), [](const ScriptRow& r) { return r.viewer != 0; });
  std::string out(kScriptHeader);
  if (with_viewer) out += fmt::format(",{}", kViewerName);
  out += '\n';
  for (const ScriptRow& r : rows) {
    const HandheldState& s = r.state;
    // {} prints the shortest text that reads back the same double.
    out += fmt::format("{},{},{},{},{},{},{},{},{},{}", r.t_s, s.gaze_x, s.gaze_y, s.axes[0].x,
                       s.axes[0].y, s.axes[1].x, s.axes[1].y, s.axes[2].x, s.axes[2].y, s.zoom);
    if (with_viewer) out += fmt::format(",{}", r.viewer);
    out += '\n';
  }
  return out;
}

int scriptViewers(const std::vector<ScriptRow>& rows) {
  int largest = 0;
  for (const ScriptRow& r : rows) largest = std::max(largest, r.viewer);
  return largest + 1;
}

std::vector<ScriptRow> rowsOfViewer(const std::vector<ScriptRow>& rows, int viewer) {
  std::vector<ScriptRow> out;
  std::copy_if(rows.begin(), rows.end(), std::back_inserter(out),
               [&](const ScriptRow& r) { return r.viewer == viewer; });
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
