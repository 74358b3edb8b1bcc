#include "metawall/wall/frame_view.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include <gtest/gtest.h>
#include <glm/vec4.hpp>

#include "metawall/wall/pyramid.h"
#include "test_walls.h"

namespace metawall::wall {
namespace {

FrameViewConfig paperConfig(ViewMode mode = ViewMode::kFoveated) {
  FrameViewConfig c;
  c.geometry = testing::paperWall();
  c.scales = defaultScales(c.geometry);
  c.border_band_px = 4;
  c.bounds = ModelBounds{glm::dvec3(-2.0, 0.0, 1.0), glm::dvec3(4.0, 3.0, 2.0)};
  c.mode = mode;
  return c;
}

std::vector<glm::dvec3> corners(const ModelBounds& b) {
  std::vector<glm::dvec3> out;
  for (int i = 0; i < 8; ++i) {
    out.emplace_back((i & 1) ? b.max.x : b.min.x, (i & 2) ? b.max.y : b.min.y,
                     (i & 4) ? b.max.z : b.min.z);
  }
  return out;
}

// A few hand-held poses: identity, a turn about the view axis, a tilt, a scaled-down view.
std::vector<std::vector<Axis2>> poses() {
  const double c = std::cos(0.7), s = std::sin(0.7);
  return {
      {{1, 0}, {0, 1}, {0, 0}},
      {{c, s}, {-s, c}, {0, 0}},
      {{1, 0}, {0, 0.5}, {0, 0.8}},
      {{0.3, 0}, {0, 0.3}, {0, 0}},
  };
}

TEST(FrameViewTest, ViewModeNamesRoundTripAndNothingElseParses) {
  for (ViewMode mode : {ViewMode::kFoveated, ViewMode::kFullres}) {
    EXPECT_EQ(parseViewMode(viewModeName(mode)), mode) << viewModeName(mode);
  }
  // The spellings command lines, stats.json and data set layouts have always used.
  EXPECT_EQ(viewModeName(ViewMode::kFoveated), "foveated");
  EXPECT_EQ(viewModeName(ViewMode::kFullres), "fullres");
  EXPECT_EQ(parseViewMode(""), std::nullopt);
  EXPECT_EQ(parseViewMode("Fullres"), std::nullopt);
  EXPECT_EQ(parseViewMode("fullres "), std::nullopt);
  EXPECT_EQ(viewModeNames(), (std::vector<std::string>{"foveated", "fullres"}));
}

TEST(FrameViewTest, GazeMapsToWallPixelsClampedLikeThePyramid) {
  const auto config = paperConfig();
  ViewInput in;
  in.gaze_x = 0.25;
  in.gaze_y = 0.75;
  auto v = computeFrameView(config, in);
  EXPECT_DOUBLE_EQ(v.gaze_x_px, 0.25 * 3072);
  EXPECT_DOUBLE_EQ(v.gaze_y_px, 0.75 * 2304);

  in.gaze_x = std::numeric_limits<double>::quiet_NaN();
  in.gaze_y = 7.0;
  v = computeFrameView(config, in);
  EXPECT_DOUBLE_EQ(v.gaze_x_px, 0.5 * 3072);
  EXPECT_DOUBLE_EQ(v.gaze_y_px, 2304);
  EXPECT_EQ(v.viewports, layoutPyramid(config.geometry, config.scales, in.gaze_x, in.gaze_y));
}

TEST(FrameViewTest, ViewportsAreThePyramidOfTheGaze) {
  for (const auto& g : testing::allWalls()) {
    FrameViewConfig config;
    config.geometry = g;
    config.scales = defaultScales(g);
    for (double gx : {0.0, 0.1, 0.5, 0.93, 1.0}) {
      ViewInput in;
      in.gaze_x = gx;
      in.gaze_y = 1.0 - gx;
      const auto v = computeFrameView(config, in);
      EXPECT_EQ(v.viewports, layoutPyramid(g, config.scales, gx, 1.0 - gx));
    }
  }
}

TEST(FrameViewTest, FullresIsOneViewportCoveringTheWholeWallAtScaleOne) {
  const auto config = paperConfig(ViewMode::kFullres);
  ViewInput in;
  in.gaze_x = 0.1;
  in.gaze_y = 0.2;
  const auto v = computeFrameView(config, in);
  ASSERT_EQ(v.viewports.size(), 1u);
  EXPECT_EQ(v.viewports[0].scale, 1);
  EXPECT_EQ(v.viewports[0].rect, config.geometry.planeRect());
  const auto lv = levelView(config, v, 0);
  EXPECT_EQ(lv.width, 3072);
  EXPECT_EQ(lv.height, 2304);
  EXPECT_EQ(lv.viewport_px, (Rect{0, 0, 3072, 2304}));
  EXPECT_TRUE(lv.higher_level_px.empty());
  EXPECT_EQ(lv.own_border_band_px, 0);
  EXPECT_EQ(lv.frustum, wallFrustum(config.geometry, v.near_plane, v.far_plane));
  // The gaze still reaches the stats in fullres mode.
  EXPECT_DOUBLE_EQ(v.gaze_x_px, 0.1 * 3072);
}

TEST(FrameViewTest, NearAndFarEncloseTheModelInEveryPoseAndZoom) {
  auto config = paperConfig();
  for (const auto& axes : poses()) {
    for (double zoom : {0.25, 1.0, 1.6}) {
      ViewInput in;
      in.axes = axes;
      in.zoom = zoom;
      const auto v = computeFrameView(config, in);
      ASSERT_GT(v.near_plane, 0.0);
      ASSERT_LT(v.near_plane, v.far_plane);
      for (const auto& p : corners(config.bounds)) {
        const glm::dvec4 e = v.model_view * glm::dvec4(p, 1.0);
        EXPECT_GE(-e.z, v.near_plane) << "zoom " << zoom;
        EXPECT_LE(-e.z, v.far_plane) << "zoom " << zoom;
      }
    }
  }
}

TEST(FrameViewTest, NearAndFarAreTightAroundTheBoundingSphere) {
  const auto config = paperConfig();
  const auto v = computeFrameView(config, ViewInput{});
  // The model's diameter after the view is 0.8 of the wall's height (hypervolume.h), so the
  // depth range is that plus the margins.
  EXPECT_NEAR(v.far_plane - v.near_plane, 0.8 * 1.95 * 1.01, 1e-9);
  // Its centre lies on the wall plane.
  EXPECT_NEAR(0.5 * (v.near_plane + v.far_plane), 2.0, 1e-9);
}

TEST(FrameViewTest, NearPlaneStaysInFrontOfTheEyeWhenZoomedIntoTheModel) {
  auto config = paperConfig();
  ViewInput in;
  in.zoom = 20.0;
  const auto v = computeFrameView(config, in);
  EXPECT_GT(v.near_plane, 0.0);
  EXPECT_GE(v.near_plane, v.far_plane * 1e-3 * (1 - 1e-12));
  EXPECT_LT(v.near_plane, v.far_plane);
}

TEST(FrameViewTest, EveryLevelSharesOneDepthRangeAndUsesItsSubFrustum) {
  const auto config = paperConfig();
  ViewInput in;
  in.gaze_x = 0.3;
  in.gaze_y = 0.6;
  in.axes = poses()[1];
  const auto v = computeFrameView(config, in);
  ASSERT_EQ(v.viewports.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    const auto lv = levelView(config, v, k);
    EXPECT_EQ(lv.level, k);
    EXPECT_EQ(lv.scale, v.viewports[k].scale);
    EXPECT_EQ(lv.viewport_px, v.viewports[k].rect);
    EXPECT_EQ(lv.width, 1024);
    EXPECT_EQ(lv.height, 768);
    EXPECT_EQ(lv.frustum.near_plane, v.near_plane);
    EXPECT_EQ(lv.frustum.far_plane, v.far_plane);
    EXPECT_EQ(lv.frustum,
              subFrustum(config.geometry, v.viewports[k].rect, v.near_plane, v.far_plane));
  }
}

TEST(FrameViewTest, LevelsStencilTheFinerLevelAndBandWhereACoarserOneSurrounds) {
  const auto config = paperConfig();
  const auto v = computeFrameView(config, ViewInput{});
  const auto l0 = levelView(config, v, 0);
  const auto l1 = levelView(config, v, 1);
  const auto l2 = levelView(config, v, 2);
  EXPECT_TRUE(l0.higher_level_px.empty());
  EXPECT_EQ(l0.higher_scale, 1);
  EXPECT_EQ(l0.own_border_band_px, 4);
  EXPECT_EQ(l1.higher_level_px, v.viewports[0].rect);
  EXPECT_EQ(l1.higher_scale, 1);
  EXPECT_EQ(l1.border_band_px, 4);  // the pushed-back band is measured in level 0's pixels
  EXPECT_EQ(l1.own_border_band_px, 4);
  EXPECT_EQ(l2.higher_level_px, v.viewports[1].rect);
  EXPECT_EQ(l2.higher_scale, 2);
  EXPECT_EQ(l2.own_border_band_px, 0);  // nothing coarser around the last level
  // The plane, so that the renderer leaves out the seam bands along the wall's edge.
  for (const auto& lv : {l0, l1, l2}) {
    EXPECT_EQ(lv.wall_px, (Rect{0, 0, config.geometry.widthPx(), config.geometry.heightPx()}));
  }

  FrameViewConfig one;
  one.geometry = testing::singleTile();
  one.scales = defaultScales(one.geometry);
  ASSERT_EQ(one.scales.size(), 1u);
  const auto lone = levelView(one, computeFrameView(one, ViewInput{}), 0);
  EXPECT_EQ(lone.own_border_band_px, 0);
  EXPECT_TRUE(lone.higher_level_px.empty());
}

TEST(FrameViewTest, WithoutADeviceTheViewIsTheIdentityAtZoomOne) {
  const auto config = paperConfig();
  const auto none = computeFrameView(config, ViewInput{});
  ViewInput identity;
  identity.axes = poses()[0];
  identity.zoom = 1.0;
  const auto explicit_identity = computeFrameView(config, identity);
  for (int c = 0; c < 4; ++c) {
    for (int r = 0; r < 4; ++r) {
      EXPECT_NEAR(none.model_view[c][r], explicit_identity.model_view[c][r], 1e-12);
    }
  }
  EXPECT_FALSE(none.hypervolume.degenerate);
  EXPECT_DOUBLE_EQ(none.hypervolume.scale, 1.0);
  EXPECT_NEAR(none.near_plane, explicit_identity.near_plane, 1e-12);
}

TEST(FrameViewTest, IsBitIdenticalForTheSameInput) {
  const auto config = paperConfig();
  ViewInput in;
  in.gaze_x = 0.71;
  in.gaze_y = 0.13;
  in.axes = poses()[2];
  in.zoom = 1.3;
  const auto a = computeFrameView(config, in);
  const auto b = computeFrameView(config, in);
  EXPECT_EQ(std::memcmp(&a.model_view, &b.model_view, sizeof(a.model_view)), 0);
  EXPECT_EQ(std::memcmp(&a.near_plane, &b.near_plane, sizeof(double)), 0);
  EXPECT_EQ(std::memcmp(&a.far_plane, &b.far_plane, sizeof(double)), 0);
  EXPECT_EQ(a.viewports, b.viewports);
}

TEST(FrameViewTest, BadBoundsAndZoomStillGiveAFiniteView) {
  auto config = paperConfig();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (const ModelBounds& b :
       {ModelBounds{glm::dvec3(nan), glm::dvec3(1.0)},
        ModelBounds{glm::dvec3(1.0), glm::dvec3(-1.0)},
        ModelBounds{glm::dvec3(3.0), glm::dvec3(3.0)},
        ModelBounds{glm::dvec3(-std::numeric_limits<double>::infinity()), glm::dvec3(0.0)}}) {
    config.bounds = b;
    for (double zoom : {nan, -1.0, 0.0}) {
      ViewInput in;
      in.zoom = zoom;
      in.axes = {{nan, 0}, {0, 0}, {0, 0}};
      const auto v = computeFrameView(config, in);
      EXPECT_TRUE(std::isfinite(v.near_plane) && std::isfinite(v.far_plane));
      EXPECT_GT(v.near_plane, 0.0);
      EXPECT_LT(v.near_plane, v.far_plane);
      for (int c = 0; c < 4; ++c) {
        for (int r = 0; r < 4; ++r) EXPECT_TRUE(std::isfinite(v.model_view[c][r]));
      }
    }
  }
}

// Without roles the lowest-numbered live device drives (as stated's primary device): device 3 is
// stale, so device 7's gaze, axes and zoom are the frame's.
TEST(FrameViewTest, ViewInputComesFromTheDrivingDevice) {
  v1::Snapshot snap;
  EXPECT_FALSE(viewInputOf(snap).has_device);
  EXPECT_DOUBLE_EQ(viewInputOf(snap).gaze_x, 0.5);
  EXPECT_EQ(viewInputOf(snap).arrival_time_us, 0u);

  for (uint32_t id : {3u, 7u}) {
    auto* d = snap.add_devices();
    d->set_device_id(id);
    d->set_stale(id == 3);
    d->set_arrival_time_us(1000 + id);
    auto* p = d->mutable_packet();
    p->set_device_id(id);
    p->set_gaze_x(0.1f * static_cast<float>(id));
    p->set_gaze_y(0.25f);
    p->set_zoom(2.0f);
    for (int a = 0; a < 3; ++a) {
      auto* ax = p->add_axes();
      ax->set_x(static_cast<float>(a + id));
      ax->set_y(0.5f);
    }
  }
  snap.set_primary_device_id(7);
  const auto in = viewInputOf(snap);
  EXPECT_TRUE(in.has_device);
  EXPECT_FLOAT_EQ(static_cast<float>(in.gaze_x), 0.7f);
  EXPECT_FLOAT_EQ(static_cast<float>(in.gaze_y), 0.25f);
  EXPECT_DOUBLE_EQ(in.zoom, 2.0);
  ASSERT_EQ(in.axes.size(), 3u);
  EXPECT_DOUBLE_EQ(in.axes[0].x, 7.0);
  EXPECT_EQ(in.arrival_time_us, 1007u);

  // With gaze prediction on, the gaze device's predicted gaze is the frame's; another
  // device's prediction changes nothing.
  auto* other = snap.add_predicted();
  other->set_device_id(3);
  other->set_gaze_x(0.9f);
  EXPECT_FLOAT_EQ(static_cast<float>(viewInputOf(snap).gaze_x), 0.7f);
  auto* predicted = snap.add_predicted();
  predicted->set_device_id(7);
  predicted->set_gaze_x(0.75f);
  predicted->set_gaze_y(0.3f);
  const auto ahead = viewInputOf(snap);
  EXPECT_FLOAT_EQ(static_cast<float>(ahead.gaze_x), 0.75f);
  EXPECT_FLOAT_EQ(static_cast<float>(ahead.gaze_y), 0.3f);
  EXPECT_DOUBLE_EQ(ahead.zoom, 2.0);  // the rest is the packet's

  // A device that carries only a head drives no gaze: the default view.
  v1::Snapshot head_only;
  auto* h = head_only.add_devices();
  h->set_device_id(2);
  h->mutable_packet()->set_carries(v1::CARRIES_HEAD);
  EXPECT_FALSE(viewInputOf(head_only).has_device);
  EXPECT_DOUBLE_EQ(viewInputOf(head_only).gaze_x, 0.5);
}

// A head device puts the eye where it is; a pose behind the wall, too far or NaN is ignored.
TEST(FrameViewTest, TheHeadDevicePlacesTheEye) {
  v1::Snapshot snap;
  auto* d = snap.add_devices();
  d->set_device_id(20);
  auto* p = d->mutable_packet();
  p->set_carries(v1::CARRIES_HEAD);
  p->mutable_head()->set_x_m(-0.5f);
  p->mutable_head()->set_y_m(0.25f);
  p->mutable_head()->set_z_m(1.5f);
  auto in = viewInputOf(snap);
  ASSERT_TRUE(in.eye_m.has_value());
  EXPECT_EQ(*in.eye_m, glm::dvec3(-0.5, 0.25, 1.5));
  for (const float z : {0.0f, -1.0f, 1e6f, std::numeric_limits<float>::quiet_NaN()}) {
    p->mutable_head()->set_z_m(z);
    EXPECT_FALSE(viewInputOf(snap).eye_m.has_value()) << z;
  }
  // A stale head is no head.
  p->mutable_head()->set_z_m(1.5f);
  d->set_stale(true);
  EXPECT_FALSE(viewInputOf(snap).eye_m.has_value());
}

// The viewer moves, the model stays: with the eye 50 cm to the left, every model point lies at the
// same place in the wall's frame (eye coordinates plus the eye), and every level's frustum leans
// as subFrustum from that eye says; with no head the view is exactly the one without.
TEST(FrameViewTest, AMovedHeadMovesTheEyeNotTheModel) {
  const FrameViewConfig config = paperConfig();
  ViewInput centred;
  ViewInput moved;
  moved.eye_m = glm::dvec3(-0.5, 0.0, 2.0);
  const FrameView a = computeFrameView(config, centred);
  const FrameView b = computeFrameView(config, moved);
  EXPECT_EQ(a.eye_m, defaultEye(config.geometry));
  EXPECT_EQ(b.eye_m, *moved.eye_m);
  for (const glm::dvec3& corner : corners(config.bounds)) {
    const glm::dvec3 wa = glm::dvec3(a.model_view * glm::dvec4(corner, 1.0)) + a.eye_m;
    const glm::dvec3 wb = glm::dvec3(b.model_view * glm::dvec4(corner, 1.0)) + b.eye_m;
    EXPECT_NEAR(glm::length(wa - wb), 0.0, 1e-12);
  }
  for (size_t level = 0; level < b.viewports.size(); ++level) {
    const LevelView la = levelView(config, a, static_cast<int>(level));
    const LevelView lb = levelView(config, b, static_cast<int>(level));
    EXPECT_EQ(lb.frustum,
              subFrustum(config.geometry, lb.viewport_px, b.near_plane, b.far_plane, b.eye_m));
    EXPECT_GT(lb.frustum.left * la.frustum.near_plane, la.frustum.left * lb.frustum.near_plane);
  }
  EXPECT_EQ(levelView(config, a, 0).frustum,
            subFrustum(config.geometry, a.viewports[0].rect, a.near_plane, a.far_plane));
}

}  // namespace
}  // namespace metawall::wall
