#include "metawall/wall/wall_file.h"

#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>

#include <array>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <tuple>
#include <vector>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "metawall/core/text.h"
#include "metawall/wall/head_frame.h"
#include "metawall/wall/roles.h"
#include "metawall/wall/viewers.h"

namespace metawall::wall {
namespace {

namespace pb = google::protobuf;
using core::Error;
using core::parseHostPort;
using core::Result;
using core::Status;

// A tile as the scan-out sinks and their output directories name it.
std::string tileName(uint32_t column, uint32_t row) {
  return fmt::format("c{}_r{}", column, row);
}

// How many tiles without a compositor one error lists by name.
constexpr size_t kNamedOrphans = 8;

// Collects the parser's first error as "line:col: message" (1-based, as editors count).
class FirstErrorCollector : public pb::io::ErrorCollector {
 public:
  void AddError(int line, pb::io::ColumnNumber column, const std::string& message) override {
    if (first_.empty()) first_ = fmt::format("{}:{}: {}", line + 1, column + 1, message);
  }
  void AddWarning(int, pb::io::ColumnNumber, const std::string&) override {}
  const std::string& first() const { return first_; }

 private:
  std::string first_;
};

// Walks the validated message with the parser's location tree at hand, so that every error can
// name where its field was written.
class Validator {
 public:
  Validator(std::string_view file, const pb::TextFormat::ParseInfoTree& tree)
      : file_(file), root_(&tree) {}

  // Location of `field` (index -1 for singular) inside `tree`, or of the block when absent.
  std::string where(const pb::TextFormat::ParseInfoTree* tree, const pb::Message& msg,
                    std::string_view field, int index = -1, std::string_view block_at = {}) const {
    const pb::FieldDescriptor* fd = msg.GetDescriptor()->FindFieldByName(std::string(field));
    if (tree != nullptr && fd != nullptr) {
      const auto loc = tree->GetLocation(fd, index);
      if (loc.line >= 0) return fmt::format("{}:{}:{}", file_, loc.line + 1, loc.column + 1);
    }
    if (!block_at.empty()) return std::string(block_at);
    return file_;
  }

  Error fail(const std::string& at, std::string_view path, std::string_view what) const {
    return Error(fmt::format("{}: {}: {}", at, path, what));
  }

  Status validate(v1::WallFile& wall) {
    const auto* t = root_;
    auto req = [&](bool has, std::string_view field) -> Status {
      if (!has) return Error(fmt::format("{}: {}: required field is missing", file_, field));
      return {};
    };
    if (wall.name().empty())
      return Error(fmt::format("{}: name: required field is missing", file_));
    for (char c : wall.name()) {
      if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-')) {
        return fail(where(t, wall, "name"), "name", "use only letters, digits, '.', '_' and '-'");
      }
    }
    if (auto s = req(wall.has_columns(), "columns"); !s) return s;
    if (auto s = req(wall.has_rows(), "rows"); !s) return s;
    if (auto s = req(wall.has_tile_width_px(), "tile_width_px"); !s) return s;
    if (auto s = req(wall.has_tile_height_px(), "tile_height_px"); !s) return s;
    if (auto s = req(wall.has_width_m(), "width_m"); !s) return s;
    if (auto s = req(wall.has_height_m(), "height_m"); !s) return s;
    if (auto s = req(wall.has_viewer_distance_m(), "viewer_distance_m"); !s) return s;

    auto inRange = [&](uint32_t v, uint32_t lo, uint32_t hi, std::string_view field) -> Status {
      if (v < lo || v > hi) {
        return fail(where(t, wall, field), field, fmt::format("{} is outside {}..{}", v, lo, hi));
      }
      return {};
    };
    if (auto s = inRange(wall.columns(), 1, kMaxTilesPerSide, "columns"); !s) return s;
    if (auto s = inRange(wall.rows(), 1, kMaxTilesPerSide, "rows"); !s) return s;
    if (auto s = inRange(wall.tile_width_px(), kMinTilePx, kMaxTilePx, "tile_width_px"); !s)
      return s;
    if (auto s = inRange(wall.tile_height_px(), kMinTilePx, kMaxTilePx, "tile_height_px"); !s) {
      return s;
    }
    if (auto s = inRange(wall.bezel_x_px(), 0, kMaxTilePx, "bezel_x_px"); !s) return s;
    if (auto s = inRange(wall.bezel_y_px(), 0, kMaxTilePx, "bezel_y_px"); !s) return s;
    auto positive = [&](double v, std::string_view field) -> Status {
      if (!std::isfinite(v) || v <= 0.0) {
        return fail(where(t, wall, field), field, fmt::format("{} must be a finite number > 0", v));
      }
      return {};
    };
    if (auto s = positive(wall.width_m(), "width_m"); !s) return s;
    if (auto s = positive(wall.height_m(), "height_m"); !s) return s;
    if (auto s = positive(wall.viewer_distance_m(), "viewer_distance_m"); !s) return s;

    if (wall.has_acuity()) {
      const double e2 = wall.acuity().e2_deg();
      if (!std::isfinite(e2) || e2 < 0.0 || e2 > 90.0) {
        return fail(where(t->GetTreeForNested(wall.GetDescriptor()->FindFieldByName("acuity"), -1),
                          wall.acuity(), "e2_deg"),
                    "acuity.e2_deg", fmt::format("{} must be in [0, 90] degrees (0 = preset)", e2));
      }
    }

    // Before the compositors: a compositor holds frames_in_flight + 1 frames of its tiles.
    if (wall.frames_in_flight() == 0) wall.set_frames_in_flight(kDefaultFramesInFlight);
    if (auto s = inRange(wall.frames_in_flight(), 1, 16, "frames_in_flight"); !s) return s;
    if (auto s = validateLevels(wall); !s) return s;
    if (auto s = validateRenderers(wall); !s) return s;
    if (auto s = validateCompositors(wall); !s) return s;
    if (auto s = validateStated(wall); !s) return s;
    if (auto s = validateAddresses(wall); !s) return s;
    if (auto s = validateUsb(wall); !s) return s;
    if (auto s = validateRoles(wall); !s) return s;
    if (auto s = validateWeb(wall); !s) return s;

    if (wall.border_band_px() == 0) wall.set_border_band_px(kDefaultBorderBandPx);
    if (wall.border_band_px() * 2 >= std::min(wall.tile_width_px(), wall.tile_height_px())) {
      return fail(where(t, wall, "border_band_px"), "border_band_px",
                  fmt::format("{} must be less than half a tile", wall.border_band_px()));
    }
    if (wall.frame_deadline_ms() == 0) wall.set_frame_deadline_ms(kDefaultFrameDeadlineMs);
    if (wall.background_rgb() > 0xffffff) {
      return fail(where(t, wall, "background_rgb"), "background_rgb",
                  fmt::format("{:#x} is not a 0xRRGGBB colour", wall.background_rgb()));
    }
    if (wall.lod() == v1::LOD_DEFAULT) wall.set_lod(v1::LOD_CLUSTER);
    if (wall.latch() == v1::LATCH_DEFAULT) wall.set_latch(v1::LATCH_DRAW);
    if (wall.fovea_tau_px() == 0) wall.set_fovea_tau_px(kDefaultFoveaTauPx);
    if (!(wall.fovea_tau_px() > 0 && wall.fovea_tau_px() <= 64)) {
      return fail(where(t, wall, "fovea_tau_px"), "fovea_tau_px",
                  fmt::format("{} must be in (0, 64] pixels", wall.fovea_tau_px()));
    }
    if (!(wall.target_frame_ms() >= 0 && wall.target_frame_ms() <= 60000)) {
      return fail(
          where(t, wall, "target_frame_ms"), "target_frame_ms",
          fmt::format("{} must be in [0, 60000] ms (0: no governor)", wall.target_frame_ms()));
    }
    if (wall.quality_floor() == 0) wall.set_quality_floor(kDefaultQualityFloor);
    if (!(wall.quality_floor() > 0 && wall.quality_floor() <= 1)) {
      return fail(where(t, wall, "quality_floor"), "quality_floor",
                  fmt::format("{} must be in (0, 1]", wall.quality_floor()));
    }
    if (wall.max_triangles_per_px() == 0) wall.set_max_triangles_per_px(kDefaultMaxTrianglesPerPx);
    if (!(wall.max_triangles_per_px() > 0 && wall.max_triangles_per_px() <= 64)) {
      return fail(
          where(t, wall, "max_triangles_per_px"), "max_triangles_per_px",
          fmt::format("{} must be in (0, 64] triangles per pixel", wall.max_triangles_per_px()));
    }
    if (wall.max_viewers() == 0) wall.set_max_viewers(1);
    if (wall.max_viewers() > static_cast<uint32_t>(kMaxViewers)) {
      return fail(where(t, wall, "max_viewers"), "max_viewers",
                  fmt::format("{} viewers, at most {}", wall.max_viewers(), kMaxViewers));
    }
    const double lead = wall.gaze_prediction().lead_ms();
    if (!(lead >= 0 && lead <= 1000)) {
      return fail(where(t, wall, "gaze_prediction"), "gaze_prediction.lead_ms",
                  fmt::format("{} must be in [0, 1000] ms (0: measured)", lead));
    }
    return {};
  }

 private:
  const pb::TextFormat::ParseInfoTree* nested(const pb::TextFormat::ParseInfoTree* tree,
                                              const pb::Message& msg, std::string_view field,
                                              int index) const {
    if (tree == nullptr) return nullptr;
    return tree->GetTreeForNested(msg.GetDescriptor()->FindFieldByName(std::string(field)), index);
  }

  Status validateLevels(const v1::WallFile& wall) {
    const uint32_t w = wallWidthPx(wall);
    const uint32_t h = wallHeightPx(wall);
    if (wall.levels_size() > static_cast<int>(kMaxLevels)) {
      return fail(where(root_, wall, "levels", static_cast<int>(kMaxLevels)), "levels",
                  fmt::format("{} levels, at most {}", wall.levels_size(), kMaxLevels));
    }
    uint32_t previous = 0;
    double previous_fraction = 1.0;
    for (int i = 0; i < wall.levels_size(); ++i) {
      const auto& level = wall.levels(i);
      const auto* lt = nested(root_, wall, "levels", i);
      const std::string block = where(root_, wall, "levels", i);
      const std::string path = fmt::format("levels[{}]", i);
      if (!level.has_scale()) return fail(block, path + ".scale", "required field is missing");
      if (level.scale() < 1 || level.scale() > 4 * kMaxTilesPerSide) {
        return fail(where(lt, level, "scale"), path + ".scale",
                    fmt::format("{} is outside 1..{}", level.scale(), 4 * kMaxTilesPerSide));
      }
      if (level.scale() <= previous) {
        return fail(
            where(lt, level, "scale"), path + ".scale",
            fmt::format("{} must be larger than the previous level's {}", level.scale(), previous));
      }
      previous = level.scale();
      if (level.has_lod_fraction()) {
        const double f = level.lod_fraction();
        if (!std::isfinite(f) || f <= 0.0 || f > 1.0) {
          return fail(where(lt, level, "lod_fraction"), path + ".lod_fraction",
                      fmt::format("{} is outside (0, 1]", f));
        }
        if (i == 0 && f != 1.0) {
          return fail(where(lt, level, "lod_fraction"), path + ".lod_fraction",
                      fmt::format("{} must be 1: the fovea draws the full mesh", f));
        }
        if (f > previous_fraction) {
          return fail(where(lt, level, "lod_fraction"), path + ".lod_fraction",
                      fmt::format("{} is larger than an inner level's {}", f, previous_fraction));
        }
        previous_fraction = f;
      }
    }
    if (wall.levels_size() > 0) {
      const auto& last = wall.levels(wall.levels_size() - 1);
      if (last.scale() * wall.tile_width_px() < w || last.scale() * wall.tile_height_px() < h) {
        return fail(where(root_, wall, "levels", wall.levels_size() - 1),
                    fmt::format("levels[{}].scale", wall.levels_size() - 1),
                    fmt::format("the last level ({}x{} px) must cover the wall ({}x{} px)",
                                last.scale() * wall.tile_width_px(),
                                last.scale() * wall.tile_height_px(), w, h));
      }
    }
    return {};
  }

  Status validateRenderers(v1::WallFile& wall) {
    const size_t levels = levelScales(wall).size();
    if (wall.renderers_size() > static_cast<int>(kMaxRenderers)) {
      return fail(where(root_, wall, "renderers", static_cast<int>(kMaxRenderers)), "renderers",
                  fmt::format("{} renderers, at most {} (one process each)", wall.renderers_size(),
                              kMaxRenderers));
    }
    if (static_cast<size_t>(wall.renderers_size()) < levels) {
      return fail(wall.renderers_size() > 0 ? where(root_, wall, "renderers", 0) : file_,
                  "renderers",
                  fmt::format("{} renderers for {} levels: every level needs at least one",
                              wall.renderers_size(), levels));
    }
    std::map<uint32_t, std::string> seen;
    for (int i = 0; i < wall.renderers_size(); ++i) {
      auto& r = *wall.mutable_renderers(i);
      const auto* rt = nested(root_, wall, "renderers", i);
      const std::string path = fmt::format("renderers[{}]", i);
      if (!r.has_id()) {
        return fail(where(root_, wall, "renderers", i), path + ".id", "required field is missing");
      }
      const std::string at = where(rt, r, "id");
      if (r.id() >= static_cast<uint32_t>(wall.renderers_size())) {
        return fail(at, path + ".id",
                    fmt::format("{} is outside 0..{}", r.id(), wall.renderers_size() - 1));
      }
      if (auto [it, fresh] = seen.emplace(r.id(), at); !fresh) {
        return fail(at, path + ".id",
                    fmt::format("{} is duplicated (first at {})", r.id(), it->second));
      }
      if (r.host().empty()) r.set_host("127.0.0.1");
      if (r.metrics_port() > 65535) {
        return fail(where(rt, r, "metrics_port"), path + ".metrics_port",
                    fmt::format("{} is outside 0..65535", r.metrics_port()));
      }
    }
    return {};
  }

  Status validateCompositors(const v1::WallFile& wall) {
    if (wall.compositors_size() == 0) {
      return Error(fmt::format("{}: compositors: at least one compositor is required", file_));
    }
    std::map<uint32_t, std::string> ids;
    // Who owns each tile: compositor id and where its tile entry was written.
    std::map<std::pair<uint32_t, uint32_t>, std::pair<uint32_t, std::string>> owner;
    for (int i = 0; i < wall.compositors_size(); ++i) {
      const auto& c = wall.compositors(i);
      const auto* ct = nested(root_, wall, "compositors", i);
      const std::string block = where(root_, wall, "compositors", i);
      const std::string path = fmt::format("compositors[{}]", i);
      if (!c.has_id()) return fail(block, path + ".id", "required field is missing");
      const std::string at = where(ct, c, "id");
      if (c.id() >= static_cast<uint32_t>(wall.compositors_size())) {
        return fail(at, path + ".id",
                    fmt::format("{} is outside 0..{}", c.id(), wall.compositors_size() - 1));
      }
      if (auto [it, fresh] = ids.emplace(c.id(), at); !fresh) {
        return fail(at, path + ".id",
                    fmt::format("{} is duplicated (first at {})", c.id(), it->second));
      }
      if (!c.listen().empty()) {
        if (auto hp = parseHostPort(c.listen()); !hp) {
          return fail(where(ct, c, "listen"), path + ".listen", hp.error().message());
        }
      }
      if (c.metrics_port() > 65535) {
        return fail(where(ct, c, "metrics_port"), path + ".metrics_port",
                    fmt::format("{} is outside 0..65535", c.metrics_port()));
      }
      if (c.tiles_size() == 0)
        return fail(block, path + ".tiles", "a compositor needs at least one tile");
      for (int j = 0; j < c.tiles_size(); ++j) {
        const auto& tile = c.tiles(j);
        const auto* tt = nested(ct, c, "tiles", j);
        const std::string tblock = where(ct, c, "tiles", j, block);
        const std::string tpath = fmt::format("{}.tiles[{}]", path, j);
        if (!tile.has_column()) return fail(tblock, tpath + ".column", "required field is missing");
        if (!tile.has_row()) return fail(tblock, tpath + ".row", "required field is missing");
        if (tile.column() >= wall.columns()) {
          return fail(where(tt, tile, "column", -1, tblock), tpath + ".column",
                      fmt::format("{} is outside 0..{}", tile.column(), wall.columns() - 1));
        }
        if (tile.row() >= wall.rows()) {
          return fail(where(tt, tile, "row", -1, tblock), tpath + ".row",
                      fmt::format("{} is outside 0..{}", tile.row(), wall.rows() - 1));
        }
        if (auto [it, fresh] =
                owner.emplace(std::pair{tile.column(), tile.row()}, std::pair{c.id(), tblock});
            !fresh) {
          const auto& [first_id, first_at] = it->second;
          return fail(
              tblock, tpath,
              first_id == c.id()
                  ? fmt::format("tile {} is listed twice by compositor {} (first at {})",
                                tileName(tile.column(), tile.row()), c.id(), first_at)
                  : fmt::format("tile {} is owned by compositors {} (at {}) and {}: give it to one",
                                tileName(tile.column(), tile.row()), first_id, first_at, c.id()));
        }
      }
      const uint64_t frame_pixels = uint64_t{wall.tile_width_px()} * wall.tile_height_px() *
                                    static_cast<uint64_t>(c.tiles_size());
      const uint64_t ring = uint64_t{wall.frames_in_flight()} + 1;
      if (frame_pixels * ring > kMaxCompositorRingPixels) {
        return fail(
            block, path + ".tiles",
            fmt::format("{} tiles of {}x{} are {} Mpx a frame, {} Mpx in its ring of {} "
                        "frames (frames_in_flight + 1), more than one compositor holds "
                        "({} Mpx): give the tiles to more compositors{}",
                        c.tiles_size(), wall.tile_width_px(), wall.tile_height_px(),
                        frame_pixels >> 20, (frame_pixels * ring) >> 20, ring,
                        kMaxCompositorRingPixels >> 20,
                        ring > kDefaultFramesInFlight + 1 ? " or lower frames_in_flight" : ""));
      }
    }
    // Every tile left over is named at once, so that a wall being split among compositors is
    // fixed in one edit; a long list is cut, as its start shows the pattern.
    std::vector<std::string> orphans;
    size_t orphan_count = 0;
    for (uint32_t row = 0; row < wall.rows(); ++row) {
      for (uint32_t col = 0; col < wall.columns(); ++col) {
        if (owner.contains({col, row})) continue;
        if (++orphan_count <= kNamedOrphans) orphans.push_back(tileName(col, row));
      }
    }
    if (orphan_count > 0) {
      std::string list = fmt::format("{}", fmt::join(orphans, ", "));
      if (orphan_count > orphans.size())
        list += fmt::format(" and {} more", orphan_count - orphans.size());
      return Error(fmt::format("{}: compositors: {} {} {} no compositor: every tile needs one",
                               file_, orphan_count == 1 ? "tile" : "tiles", list,
                               orphan_count == 1 ? "belongs to" : "belong to"));
    }
    return {};
  }

  // Each role's list: at most kMaxRoleDevices ids, none twice; the head frame's origin and axes.
  Status validateRoles(const v1::WallFile& wall) {
    const auto* tree = nested(root_, wall, "roles", -1);
    const auto& roles = wall.roles();
    const std::array<std::pair<const google::protobuf::RepeatedField<uint32_t>*, const char*>, 4>
        lists{{{&roles.gaze(), "gaze"},
               {&roles.orientation(), "orientation"},
               {&roles.head(), "head"},
               {&roles.viewers(), "viewers"}}};
    for (const auto& [ids, name] : lists) {
      const std::string path = fmt::format("roles.{}", name);
      if (ids->size() > kMaxRoleDevices) {
        return fail(where(tree, roles, name, kMaxRoleDevices), path,
                    fmt::format("{} devices, at most {}", ids->size(), kMaxRoleDevices));
      }
      for (int i = 0; i < ids->size(); ++i) {
        for (int j = 0; j < i; ++j) {
          if (ids->Get(i) == ids->Get(j)) {
            return fail(where(tree, roles, name, i), path,
                        fmt::format("device {} is listed twice", ids->Get(i)));
          }
        }
      }
    }
    if (wall.has_head_frame()) {
      if (auto t = headTransformOf(wall.head_frame()); !t) {
        // The transform's error names the field (head_frame.axes: ...).
        return Error(fmt::format("{}: {}", where(root_, wall, "head_frame"), t.error().message()));
      }
    }
    return {};
  }

  // The web handheld: its address and URL for form, its defaults filled in, and its range of
  // device ids within max_phones and clear of the USB pointers' ids. Whether each of those
  // devices has a key in keys_file is metawall-webd's check (it reads the keys file).
  Status validateWeb(v1::WallFile& wall) {
    if (!wall.has_web()) return {};
    auto* web = wall.mutable_web();
    const auto* tree = nested(root_, wall, "web", -1);
    const std::string block = where(root_, wall, "web");
    if (!web->listen().empty()) {
      if (auto hp = parseHostPort(web->listen()); !hp) {
        return fail(where(tree, *web, "listen", -1, block), "web.listen", hp.error().message());
      }
    }
    const std::string_view url = web->public_url();
    if (!url.empty()) {
      const bool scheme = url.starts_with("http://") || url.starts_with("https://");
      const size_t host_at = url.find("://") + 3;
      bool clean = true;
      for (const char c : url) {
        clean = clean && c > ' ' && c < 0x7f && c != '#' && c != '?';
      }
      if (!scheme || !clean || host_at >= url.size() || url[host_at] == '/') {
        return fail(where(tree, *web, "public_url", -1, block), "web.public_url",
                    fmt::format("'{}' is not an http:// or https:// URL without a query or "
                                "fragment (the page's token goes in the fragment)",
                                url));
      }
    }
    if (web->first_device() == 0) web->set_first_device(kDefaultWebFirstDevice);
    if (web->max_phones() == 0) web->set_max_phones(kDefaultWebMaxPhones);
    if (web->max_phones() > kMaxWebPhones) {
      return fail(where(tree, *web, "max_phones", -1, block), "web.max_phones",
                  fmt::format("{} is outside 1..{}", web->max_phones(), kMaxWebPhones));
    }
    const uint64_t last = uint64_t{web->first_device()} + web->max_phones() - 1;
    if (last > UINT32_MAX) {
      return fail(where(tree, *web, "first_device", -1, block), "web.first_device",
                  fmt::format("{} + {} phones runs past the last device id", web->first_device(),
                              web->max_phones()));
    }
    for (int i = 0; i < wall.usb_pointers_size(); ++i) {
      const uint32_t id = wall.usb_pointers(i).device_id();
      if (id >= web->first_device() && id <= last) {
        return fail(where(tree, *web, "first_device", -1, block), "web.first_device",
                    fmt::format("the web devices {}..{} include device {} of usb_pointers[{}] "
                                "(at {}): give the phones other ids",
                                web->first_device(), last, id, i,
                                where(nested(root_, wall, "usb_pointers", i), wall.usb_pointers(i),
                                      "device_id", -1, where(root_, wall, "usb_pointers", i))));
      }
    }
    return {};
  }

  Status validateStated(v1::WallFile& wall) {
    auto* st = wall.mutable_stated();
    const auto* tree = nested(root_, wall, "stated", -1);
    if (!st->udp().empty()) {
      if (auto hp = parseHostPort(st->udp()); !hp) {
        return fail(where(tree, *st, "udp"), "stated.udp", hp.error().message());
      }
    }
    if (!st->http().empty()) {
      if (auto hp = parseHostPort(st->http()); !hp) {
        return fail(where(tree, *st, "http"), "stated.http", hp.error().message());
      }
    }
    const std::string_view q = st->query();
    if (!q.empty()) {
      if (q.starts_with("tcp:")) {
        if (auto hp = parseHostPort(q.substr(4)); !hp) {
          return fail(where(tree, *st, "query"), "stated.query", hp.error().message());
        }
      } else if (!q.starts_with("unix:") || q.size() == 5) {
        return fail(where(tree, *st, "query"), "stated.query",
                    fmt::format("'{}' is neither tcp:HOST:PORT nor unix:PATH", q));
      }
    }
    if (st->stale_after_ms() == 0) st->set_stale_after_ms(kDefaultStaleAfterMs);
    return {};
  }

  // No two listeners of the wall may share an address: the second daemon to start would fail to
  // bind, and the wall would not come up. Called once every address has been checked for form
  // and renderer hosts have their default. Port 0 asks the kernel for a free port, so it never
  // clashes. TCP and UDP have separate ports, so stated.udp only clashes with another UDP
  // endpoint. Hosts compare as written (names case-insensitively): without resolving them,
  // "localhost" and "127.0.0.1" are not known to be one machine.
  Status validateAddresses(const v1::WallFile& wall) {
    struct Endpoint {
      std::string path;
      std::string at;
    };
    std::map<std::tuple<bool, std::string, uint16_t>, Endpoint> seen;
    auto add = [&](bool udp, std::string_view host, uint32_t port, std::string path,
                   std::string at) -> Status {
      if (port == 0) return {};
      const auto key = std::tuple{udp, core::lowerAscii(host), static_cast<uint16_t>(port)};
      Endpoint here{std::move(path), std::move(at)};
      if (auto [it, fresh] = seen.emplace(key, here); !fresh) {
        return fail(here.at, here.path,
                    fmt::format("{} is also the address of {} (at {}): only one listener "
                                "can bind it",
                                core::formatHostPort(host, static_cast<uint16_t>(port)),
                                it->second.path, it->second.at));
      }
      return {};
    };
    auto addText = [&](bool udp, std::string_view text, std::string path,
                       std::string at) -> Status {
      auto hp = parseHostPort(text);  // form already checked: every text here parses
      if (!hp) return {};
      return add(udp, hp->host, hp->port, std::move(path), std::move(at));
    };
    const auto& st = wall.stated();
    const auto* stree = nested(root_, wall, "stated", -1);
    if (!st.udp().empty()) {
      if (auto s = addText(true, st.udp(), "stated.udp", where(stree, st, "udp")); !s) return s;
    }
    if (std::string_view q = st.query(); q.starts_with("tcp:")) {
      if (auto s = addText(false, q.substr(4), "stated.query", where(stree, st, "query")); !s)
        return s;
    }
    if (!st.http().empty()) {
      if (auto s = addText(false, st.http(), "stated.http", where(stree, st, "http")); !s) return s;
    }
    for (int i = 0; i < wall.compositors_size(); ++i) {
      const auto& c = wall.compositors(i);
      const auto* ct = nested(root_, wall, "compositors", i);
      const std::string path = fmt::format("compositors[{}]", i);
      // With no listen address the command line gives it, and the metrics host with it.
      if (c.listen().empty()) continue;
      auto hp = parseHostPort(c.listen());
      if (!hp) continue;
      if (auto s = add(false, hp->host, hp->port, path + ".listen", where(ct, c, "listen")); !s)
        return s;
      // The compositor serves /metrics on its listen host (compositord).
      if (auto s = add(false, hp->host, c.metrics_port(), path + ".metrics_port",
                       where(ct, c, "metrics_port"));
          !s)
        return s;
    }
    if (wall.has_web() && !wall.web().listen().empty()) {
      const auto* wt = nested(root_, wall, "web", -1);
      if (auto s = addText(false, wall.web().listen(), "web.listen",
                           where(wt, wall.web(), "listen", -1, where(root_, wall, "web")));
          !s)
        return s;
    }
    for (int i = 0; i < wall.renderers_size(); ++i) {
      const auto& r = wall.renderers(i);
      const auto* rt = nested(root_, wall, "renderers", i);
      if (auto s = add(false, r.host(), r.metrics_port(),
                       fmt::format("renderers[{}].metrics_port", i), where(rt, r, "metrics_port"));
          !s)
        return s;
    }
    return {};
  }

  Status validateUsb(const v1::WallFile& wall) {
    std::map<uint32_t, std::string> devices;
    for (int i = 0; i < wall.usb_pointers_size(); ++i) {
      const auto& p = wall.usb_pointers(i);
      const auto* pt = nested(root_, wall, "usb_pointers", i);
      const std::string block = where(root_, wall, "usb_pointers", i);
      const std::string path = fmt::format("usb_pointers[{}]", i);
      for (std::string_view f : {"vendor_id", "product_id", "device_id"}) {
        const auto* fd = p.GetDescriptor()->FindFieldByName(std::string(f));
        if (!p.GetReflection()->HasField(p, fd)) {
          return fail(block, fmt::format("{}.{}", path, f), "required field is missing");
        }
      }
      if (p.vendor_id() > 0xffff) {
        return fail(where(pt, p, "vendor_id"), path + ".vendor_id",
                    fmt::format("{:#x} is not a 16-bit USB id", p.vendor_id()));
      }
      if (p.product_id() > 0xffff) {
        return fail(where(pt, p, "product_id"), path + ".product_id",
                    fmt::format("{:#x} is not a 16-bit USB id", p.product_id()));
      }
      if (p.kind() == v1::UsbPointer::KIND_UNSPECIFIED) {
        return fail(block, path + ".kind", "say RELATIVE_MOUSE or ABSOLUTE_POINTER");
      }
      if (!std::isfinite(p.pixels_per_count()) || p.pixels_per_count() < 0.0) {
        return fail(where(pt, p, "pixels_per_count"), path + ".pixels_per_count",
                    "must be a finite number >= 0 (0 = 1)");
      }
      const std::string at = where(pt, p, "device_id");
      if (auto [it, fresh] = devices.emplace(p.device_id(), at); !fresh) {
        return fail(at, path + ".device_id",
                    fmt::format("{} is duplicated (first at {})", p.device_id(), it->second));
      }
    }
    return {};
  }

  std::string file_;
  const pb::TextFormat::ParseInfoTree* root_;
};

}  // namespace

uint32_t wallWidthPx(const v1::WallFile& wall) {
  return wall.columns() * wall.tile_width_px() + (wall.columns() - 1) * wall.bezel_x_px();
}

uint32_t wallHeightPx(const v1::WallFile& wall) {
  return wall.rows() * wall.tile_height_px() + (wall.rows() - 1) * wall.bezel_y_px();
}

std::vector<uint32_t> levelScales(const v1::WallFile& wall) {
  std::vector<uint32_t> scales;
  for (const auto& level : wall.levels()) scales.push_back(level.scale());
  if (!scales.empty()) return scales;
  const uint32_t w = wallWidthPx(wall);
  const uint32_t h = wallHeightPx(wall);
  const uint32_t last = std::max((w + wall.tile_width_px() - 1) / wall.tile_width_px(),
                                 (h + wall.tile_height_px() - 1) / wall.tile_height_px());
  for (uint32_t s = 1; s <= last; ++s) scales.push_back(s);
  return scales;
}

namespace {

// The parser's message for a mistyped field, `Message type "metawall.v1.WallFile" has no field
// named "colums".`, with `; did you mean "columns"?` in place of the full stop when one of that
// message's fields is within two edits. Any other message is returned as it is.
std::string withFieldSuggestion(const std::string& message) {
  constexpr std::string_view kType = "Message type \"";
  constexpr std::string_view kField = "\" has no field named \"";
  const size_t type_at = message.find(kType);
  if (type_at == std::string::npos) return message;
  const size_t type_begin = type_at + kType.size();
  const size_t field_at = message.find(kField, type_begin);
  if (field_at == std::string::npos) return message;
  const size_t field_begin = field_at + kField.size();
  const size_t field_end = message.find('"', field_begin);
  if (field_end == std::string::npos) return message;
  const std::string type = message.substr(type_begin, field_at - type_begin);
  const std::string_view word =
      std::string_view(message).substr(field_begin, field_end - field_begin);
  const pb::Descriptor* d = v1::WallFile::descriptor()->file()->pool()->FindMessageTypeByName(type);
  if (d == nullptr) return message;
  std::vector<std::string_view> fields;
  for (int i = 0; i < d->field_count(); ++i) fields.push_back(d->field(i)->name());
  const auto match = core::closestMatch(word, fields);
  if (!match) return message;
  std::string out = message;
  if (out.ends_with('.')) out.pop_back();
  return fmt::format("{}; did you mean \"{}\"?", out, *match);
}

}  // namespace

Result<v1::WallFile> parseWallFile(std::string_view text, std::string_view name) {
  v1::WallFile wall;
  pb::TextFormat::Parser parser;
  FirstErrorCollector errors;
  pb::TextFormat::ParseInfoTree tree;
  parser.RecordErrorsTo(&errors);
  parser.WriteLocationsTo(&tree);
  if (!parser.ParseFromString(std::string(text), &wall)) {
    return Error(fmt::format(
        "{}:{}", name,
        errors.first().empty() ? " cannot parse" : withFieldSuggestion(errors.first())));
  }
  Validator validator(name, tree);
  if (auto s = validator.validate(wall); !s) return s.error();
  return wall;
}

Result<v1::WallFile> loadWallFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error(fmt::format("{}: cannot open: {}", path, std::strerror(errno)));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return Error(fmt::format("{}: cannot read", path));
  return parseWallFile(text.str(), path);
}

uint64_t wallFingerprint(const v1::WallFile& wall) {
  std::string canon = fmt::format(
      "v1 {}x{} {}x{} bezel {}x{} {:.6f}x{:.6f}m d{:.6f} acuity {} {:.6f} r{}", wall.columns(),
      wall.rows(), wall.tile_width_px(), wall.tile_height_px(), wall.bezel_x_px(),
      wall.bezel_y_px(), wall.width_m(), wall.height_m(), wall.viewer_distance_m(),
      static_cast<int>(wall.acuity().preset()), wall.acuity().e2_deg(), wall.renderers_size());
  for (const auto& level : wall.levels()) {
    canon += fmt::format(" L{}", level.scale());
    if (level.has_lod_fraction()) canon += fmt::format("/{:.6f}", level.lod_fraction());
  }
  uint64_t h = 0xcbf29ce484222325ULL;  // FNV-1a 64
  for (unsigned char c : canon) {
    h ^= c;
    h *= 0x100000001b3ULL;
  }
  return h;
}

}  // namespace metawall::wall
