#include "metawall/wall/from_wall_file.h"

#include "metawall/wall/pyramid.h"

namespace metawall::wall {

WallGeometry geometryOf(const v1::WallFile& file) {
  WallGeometry g;
  g.columns = static_cast<int>(file.columns());
  g.rows = static_cast<int>(file.rows());
  g.tile_width_px = static_cast<int>(file.tile_width_px());
  g.tile_height_px = static_cast<int>(file.tile_height_px());
  g.bezel_x_px = static_cast<int>(file.bezel_x_px());
  g.bezel_y_px = static_cast<int>(file.bezel_y_px());
  g.width_m = file.width_m();
  g.height_m = file.height_m();
  g.viewer_distance_m = file.viewer_distance_m();
  return g;
}

AcuityModel acuityOf(const v1::WallFile& file) {
  AcuityModel model = file.acuity().preset() == v1::Acuity::GUENTER2012 ? AcuityModel::guenter2012()
                                                                        : AcuityModel::coren();
  if (file.acuity().e2_deg() > 0.0) model.e2_deg = file.acuity().e2_deg();
  return model;
}

std::vector<LevelSpec> levelSpecsOf(const v1::WallFile& file) {
  std::vector<LevelSpec> levels;
  for (const auto& level : file.levels()) {
    LevelSpec spec;
    spec.scale = static_cast<int>(level.scale());
    if (level.has_lod_fraction()) spec.lod_fraction = level.lod_fraction();
    levels.push_back(spec);
  }
  if (levels.empty()) {
    for (int s : defaultScales(geometryOf(file))) levels.push_back({s, std::nullopt});
  }
  return levels;
}

std::vector<int> scalesOf(const std::vector<LevelSpec>& levels) {
  std::vector<int> scales;
  for (const auto& level : levels) scales.push_back(level.scale);
  return scales;
}

}  // namespace metawall::wall
