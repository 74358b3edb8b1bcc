// Walls shared by the libs/wall tests.
#pragma once

#include <vector>

#include "metawall/wall/geometry.h"

namespace metawall::wall::testing {

// The paper's example: 3x3 tiles of 1024x768, 2.6 m × 1.95 m, viewer at 2 m; no bezels.
inline WallGeometry paperWall() {
  return WallGeometry{.columns = 3,
                      .rows = 3,
                      .tile_width_px = 1024,
                      .tile_height_px = 768,
                      .width_m = 2.6,
                      .height_m = 1.95,
                      .viewer_distance_m = 2.0};
}

// A wide 5x2 wall of HD panels with bezels: its last levels outgrow the wall, first in height.
inline WallGeometry bezelWall() {
  return WallGeometry{.columns = 5,
                      .rows = 2,
                      .tile_width_px = 1920,
                      .tile_height_px = 1080,
                      .bezel_x_px = 12,
                      .bezel_y_px = 14,
                      .width_m = 9648 * 0.000545,
                      .height_m = 2174 * 0.000545,
                      .viewer_distance_m = 3.0};
}

// One projector.
inline WallGeometry singleTile() {
  return WallGeometry{.columns = 1,
                      .rows = 1,
                      .tile_width_px = 800,
                      .tile_height_px = 600,
                      .width_m = 1.6,
                      .height_m = 1.2,
                      .viewer_distance_m = 1.5};
}

// Odd sizes everywhere, so that every halving rounds.
inline WallGeometry oddWall() {
  return WallGeometry{.columns = 3,
                      .rows = 2,
                      .tile_width_px = 1023,
                      .tile_height_px = 767,
                      .bezel_x_px = 5,
                      .bezel_y_px = 3,
                      .width_m = 3.1,
                      .height_m = 1.6,
                      .viewer_distance_m = 2.5};
}

inline std::vector<WallGeometry> allWalls() {
  return {paperWall(), bezelWall(), singleTile(), oddWall()};
}

}  // namespace metawall::wall::testing
