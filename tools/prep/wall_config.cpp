#include "wall_config.h"

#include "metawall/wall/pyramid.h"

namespace metawall::prep {

wall::WallGeometry geometryOf(const v1::WallFile& w) {
  wall::WallGeometry g;
  g.columns = static_cast<int>(w.columns());
  g.rows = static_cast<int>(w.rows());
  g.tile_width_px = static_cast<int>(w.tile_width_px());
  g.tile_height_px = static_cast<int>(w.tile_height_px());
  g.bezel_x_px = static_cast<int>(w.bezel_x_px());
  g.bezel_y_px = static_cast<int>(w.bezel_y_px());
  g.width_m = w.width_m();
  g.height_m = w.height_m();
  g.viewer_distance_m = w.viewer_distance_m();
  return g;
}

wall::AcuityModel acuityOf(const v1::WallFile& w) {
  wall::AcuityModel model = w.acuity().preset() == v1::Acuity::GUENTER2012
                                ? wall::AcuityModel::guenter2012()
                                : wall::AcuityModel::coren();
  if (w.acuity().e2_deg() > 0.0) model.e2_deg = w.acuity().e2_deg();
  return model;
}

std::vector<wall::LevelSpec> levelSpecsOf(const v1::WallFile& w) {
  std::vector<wall::LevelSpec> levels;
  for (const auto& level : w.levels()) {
    wall::LevelSpec spec;
    spec.scale = static_cast<int>(level.scale());
    if (level.has_lod_fraction()) spec.lod_fraction = level.lod_fraction();
    levels.push_back(spec);
  }
  if (levels.empty()) {
    for (int s : wall::defaultScales(geometryOf(w))) levels.push_back({s, std::nullopt});
  }
  return levels;
}

std::vector<int> scalesOf(const std::vector<wall::LevelSpec>& levels) {
  std::vector<int> scales;
  for (const auto& level : levels) scales.push_back(level.scale);
  return scales;
}

}  // namespace metawall::prep
