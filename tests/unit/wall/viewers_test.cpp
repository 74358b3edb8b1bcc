#include "metawall/wall/viewers.h"

#include <gtest/gtest.h>

#include "metawall/wall/planner.h"
#include "test_walls.h"

namespace metawall::wall {
namespace {

using testing::paperWall;

const std::vector<int> kPaperScales = {1, 2, 3};
const std::vector<double> kPaperFractions = {1.0, 0.2, 0.1};
constexpr int kBand = 4;

v1::DeviceState device(uint32_t id, bool stale, double x, double y, uint32_t carries = 0) {
  v1::DeviceState d;
  d.set_device_id(id);
  d.set_stale(stale);
  d.mutable_packet()->set_device_id(id);
  d.mutable_packet()->set_carries(carries);
  d.mutable_packet()->set_gaze_x(static_cast<float>(x));
  d.mutable_packet()->set_gaze_y(static_cast<float>(y));
  return d;
}

v1::Snapshot snapshotOf(std::initializer_list<v1::DeviceState> devices) {
  v1::Snapshot s;
  for (const auto& d : devices) *s.add_devices() = d;
  return s;
}

std::vector<std::optional<uint32_t>> devicesOf(const std::vector<ViewerGaze>& viewers) {
  std::vector<std::optional<uint32_t>> ids;
  for (const auto& v : viewers) ids.push_back(v.device);
  return ids;
}

ViewerSplit split(std::vector<ViewerGaze> viewers, int renderers = 10) {
  auto s = splitViewers(paperWall(), kPaperScales, kPaperFractions, viewers, renderers, kBand);
  EXPECT_TRUE(s.ok()) << s.error().message();
  return s.ok() ? *s : ViewerSplit{};
}

std::vector<int> countsOf(const ViewerSplit& s) {
  std::vector<int> n;
  for (const auto& g : s.groups) n.push_back(static_cast<int>(g.renderer_ids.size()));
  return n;
}

TEST(ViewersOf, OneViewerIsTheGazeRolesDeviceAsBefore) {
  const auto s = snapshotOf(
      {device(1, true, 0.1, 0.1), device(3, false, 0.2, 0.3), device(5, false, 0.8, 0.7)});
  const auto one = viewersOf(s, v1::Roles{}, 1);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].device, 3u);
  EXPECT_FLOAT_EQ(static_cast<float>(one[0].gaze_x), 0.2f);
  // Several: every other live gaze device in id order; the stale one is no viewer.
  EXPECT_EQ(devicesOf(viewersOf(s, v1::Roles{}, 4)),
            (std::vector<std::optional<uint32_t>>{3u, 5u}));
}

TEST(ViewersOf, NoDeviceIsOneViewerAtTheCentre) {
  const auto none = viewersOf(v1::Snapshot{}, v1::Roles{}, 4);
  ASSERT_EQ(none.size(), 1u);
  EXPECT_EQ(none[0], ViewerGaze{});
}

TEST(ViewersOf, TheWallFilesViewersComeInItsOrderAndAHeadTrackerIsNone) {
  const auto s =
      snapshotOf({device(1, false, 0.1, 0.1), device(2, false, 0.5, 0.5),
                  device(4, false, 0.3, 0.3, v1::CARRIES_HEAD), device(7, false, 0.9, 0.9)});
  v1::Roles roles;
  EXPECT_EQ(devicesOf(viewersOf(s, roles, 4)), (std::vector<std::optional<uint32_t>>{1u, 2u, 7u}));
  roles.add_viewers(7);
  roles.add_viewers(4);
  roles.add_viewers(9);
  EXPECT_EQ(devicesOf(viewersOf(s, roles, 4)), (std::vector<std::optional<uint32_t>>{1u, 7u}));
  roles.clear_viewers();
  EXPECT_EQ(devicesOf(viewersOf(s, roles, 2)), (std::vector<std::optional<uint32_t>>{1u, 2u}));
}

TEST(ViewersOf, APredictedGazeIsDrawnFor) {
  auto s = snapshotOf({device(1, false, 0.1, 0.1), device(2, false, 0.5, 0.5)});
  auto* p = s.add_predicted();
  p->set_device_id(2);
  p->set_gaze_x(0.6f);
  p->set_gaze_y(0.4f);
  const auto v = viewersOf(s, v1::Roles{}, 2);
  ASSERT_EQ(v.size(), 2u);
  EXPECT_FLOAT_EQ(static_cast<float>(v[1].gaze_x), 0.6f);
  EXPECT_FLOAT_EQ(static_cast<float>(v[1].gaze_y), 0.4f);
}

// One viewer: the planner's split, the same renderers on the same levels.
TEST(SplitViewers, OneViewerIsThePlannersSevenTwoOne) {
  const ViewerSplit s = split({ViewerGaze{.device = 0, .gaze_x = 0.3, .gaze_y = 0.6}});
  ASSERT_EQ(s.groups.size(), 3u);
  EXPECT_EQ(countsOf(s), (std::vector<int>{7, 2, 1}));
  EXPECT_EQ(s.groups[0].renderer_ids, (std::vector<int>{0, 1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(s.groups[2].renderer_ids, (std::vector<int>{9}));
  EXPECT_EQ(s.groups[1].viewport, layoutPyramid(paperWall(), kPaperScales, 0.3, 0.6)[1]);
  EXPECT_EQ(s.served, (std::vector<bool>{true}));
  EXPECT_EQ(s.dropped_viewports, 0);
  auto plan = renderersPerLevel(kPaperFractions, 10);
  ASSERT_TRUE(plan.ok());
  EXPECT_EQ(countsOf(s), *plan);
}

// Two viewers apart: viewer 1 gets a fovea and a level 1, never a last level; the renderers
// follow the work (two foveae of the full LOD against the outer levels' fractions).
TEST(SplitViewers, TwoViewersApartShareTheRenderersByWork) {
  const ViewerSplit s = split({ViewerGaze{.device = 0, .gaze_x = 0.15, .gaze_y = 0.2},
                               ViewerGaze{.device = 1, .gaze_x = 0.85, .gaze_y = 0.8}});
  ASSERT_EQ(s.groups.size(), 5u);
  std::vector<std::pair<int, int>> order;
  for (const auto& g : s.groups) order.emplace_back(g.viewer, g.level);
  EXPECT_EQ(order, (std::vector<std::pair<int, int>>{{0, 0}, {0, 1}, {0, 2}, {1, 0}, {1, 1}}));
  // The two foveae tie; the planner's rule takes the surplus renderer from the first of them.
  EXPECT_EQ(countsOf(s), (std::vector<int>{3, 1, 1, 4, 1}));
  int next = 0;
  for (const auto& g : s.groups) {
    for (int id : g.renderer_ids) EXPECT_EQ(id, next++);
  }
  EXPECT_EQ(next, 10);
  EXPECT_EQ(s.served, (std::vector<bool>{true, true}));
}

// A viewer looking where another already does is served by that fovea: nothing drawn twice.
TEST(SplitViewers, AViewerInsideAnothersFoveaAddsNothing) {
  const ViewerSplit s = split({ViewerGaze{.device = 0, .gaze_x = 0.5, .gaze_y = 0.5},
                               ViewerGaze{.device = 1, .gaze_x = 0.5, .gaze_y = 0.5}});
  EXPECT_EQ(s.groups.size(), 3u);
  EXPECT_EQ(countsOf(s), (std::vector<int>{7, 2, 1}));
  EXPECT_EQ(s.served, (std::vector<bool>{true, true}));
}

// Four viewers in the corners want nine viewports: the paper's ten renderers draw them all; six
// (the demo wall's) leave the last viewers' level 1 out, counted, and every fovea still gets its
// own renderer.
TEST(SplitViewers, FourViewersOnSixRenderersDropTheLastViewportsAndServeEveryFovea) {
  const std::vector<ViewerGaze> corners = {ViewerGaze{.device = 0, .gaze_x = 0.1, .gaze_y = 0.1},
                                           ViewerGaze{.device = 1, .gaze_x = 0.9, .gaze_y = 0.1},
                                           ViewerGaze{.device = 2, .gaze_x = 0.1, .gaze_y = 0.9},
                                           ViewerGaze{.device = 3, .gaze_x = 0.9, .gaze_y = 0.9}};
  const ViewerSplit all = split(corners);
  EXPECT_EQ(all.groups.size(), 9u);
  EXPECT_EQ(all.dropped_viewports, 0);
  const ViewerSplit s = split(corners, 6);
  EXPECT_EQ(s.groups.size(), 6u);
  EXPECT_EQ(s.dropped_viewports, 3);
  EXPECT_EQ(s.served, (std::vector<bool>(4, true)));
  for (const auto& g : s.groups) EXPECT_EQ(g.renderer_ids.size(), 1u);
  // Fewer renderers than foveae: the later viewers go unserved, never an error.
  const ViewerSplit few = split({ViewerGaze{.device = 0, .gaze_x = 0.1, .gaze_y = 0.1},
                                 ViewerGaze{.device = 1, .gaze_x = 0.9, .gaze_y = 0.1},
                                 ViewerGaze{.device = 2, .gaze_x = 0.1, .gaze_y = 0.9},
                                 ViewerGaze{.device = 3, .gaze_x = 0.9, .gaze_y = 0.9}},
                                4);
  EXPECT_EQ(few.groups.size(), 4u);
  EXPECT_EQ(few.served, (std::vector<bool>{true, true, false, false}));
  EXPECT_EQ(few.dropped_viewports, 5);
}

TEST(SplitViewers, RefusesWhatCannotBeSplit) {
  const std::vector<ViewerGaze> five(5);
  EXPECT_FALSE(splitViewers(paperWall(), kPaperScales, kPaperFractions, five, 10, kBand).ok());
  EXPECT_FALSE(splitViewers(paperWall(), kPaperScales, kPaperFractions, {}, 10, kBand).ok());
  const std::vector<ViewerGaze> one(1);
  EXPECT_FALSE(splitViewers(paperWall(), kPaperScales, kPaperFractions, one, 2, kBand).ok());
  const std::vector<double> two = {1.0, 0.2};
  EXPECT_FALSE(splitViewers(paperWall(), kPaperScales, two, one, 10, kBand).ok());
}

// The work of a viewport is the model in it: the viewer who looks at most of the model gets the
// most renderers; without probes every viewport costs its level's fraction, as the planner has it.
TEST(ModelWork, RenderersGoWhereTheModelIs) {
  // With the identity as the projection, model (x, y) is NDC (x, y): (0.6, -0.4) is the wall's
  // (0.8, 0.7), (-0.6, 0.4) its (0.2, 0.3).
  std::vector<ModelWork::Probe> probes;
  for (int i = 0; i < 90; ++i) probes.push_back({{0.6 + 0.001 * i, -0.4, 0.0}, 100});
  for (int i = 0; i < 10; ++i) probes.push_back({{-0.6, 0.4 - 0.001 * i, 0.0}, 100});
  ModelWork work(probes, kPaperFractions);
  work.project(glm::dmat4(1.0), paperWall().planeRect());
  EXPECT_DOUBLE_EQ(work.trianglesIn(paperWall().planeRect()), 10000.0);
  const std::vector<ViewerGaze> viewers = {ViewerGaze{.device = 0, .gaze_x = 0.2, .gaze_y = 0.3},
                                           ViewerGaze{.device = 1, .gaze_x = 0.8, .gaze_y = 0.7}};
  auto s = splitViewers(paperWall(), kPaperScales, kPaperFractions, viewers, 10, kBand,
                        work.viewportWork());
  ASSERT_TRUE(s.ok()) << s.error().message();
  ASSERT_EQ(s->groups.size(), 5u);
  EXPECT_EQ(s->groups[3].viewer, 1);
  EXPECT_GT(s->groups[3].renderer_ids.size(), s->groups[0].renderer_ids.size() + 2)
      << "viewer 1's fovea holds nine tenths of the model";
  // No probes: the planner's work.
  ModelWork none({}, kPaperFractions);
  none.project(glm::dmat4(1.0), paperWall().planeRect());
  EXPECT_FALSE(none.viewportWork());
}

TEST(AssignmentOf, EveryRendererHasOneGroupAndARank) {
  const ViewerSplit s = split({ViewerGaze{.device = 0, .gaze_x = 0.15, .gaze_y = 0.2},
                               ViewerGaze{.device = 1, .gaze_x = 0.85, .gaze_y = 0.8}});
  for (int id = 0; id < 10; ++id) {
    const auto a = assignmentOf(s, id);
    ASSERT_TRUE(a.has_value()) << id;
    const auto& ids = s.groups[a->group].renderer_ids;
    EXPECT_EQ(a->count, ids.size());
    EXPECT_EQ(ids[a->rank], id);
  }
  EXPECT_FALSE(assignmentOf(s, 10).has_value());
  EXPECT_FALSE(assignmentOf(s, -1).has_value());
}

// Finer levels of every viewer win with a pushed band; of one level, the earlier viewer.
TEST(WinnersOver, FinerLevelsPushAndTheEarlierViewerOfALevelWins) {
  // Overlapping pyramids: viewer 1 a fovea's width to the right of viewer 0.
  const ViewerSplit s = split({ViewerGaze{.device = 0, .gaze_x = 0.4, .gaze_y = 0.5},
                               ViewerGaze{.device = 1, .gaze_x = 0.6, .gaze_y = 0.5}});
  ASSERT_EQ(s.groups.size(), 5u);  // (0,0) (0,1) (0,2) (1,0) (1,1)
  // Viewer 0's fovea: nothing wins over it.
  EXPECT_TRUE(winnersOver(s, 0).empty());
  const auto interior = [](const Rect& r, int b) {
    return Rect{r.x + b, r.y + b, r.width - 2 * b, r.height - 2 * b};
  };
  const Rect f0 = s.groups[0].viewport.rect, l0 = s.groups[1].viewport.rect,
             f1 = s.groups[3].viewport.rect;
  // Viewer 1's fovea: viewer 0's fovea (same level, no push).
  EXPECT_EQ(winnersOver(s, 3), (std::vector<WinningViewport>{{f0, 1, false, interior(f0, kBand)}}));
  // Viewer 1's level 1: both foveae (pushed) and viewer 0's level 1 (same level), whose band is
  // twice as wide in wall pixels.
  EXPECT_EQ(winnersOver(s, 4),
            (std::vector<WinningViewport>{{f0, 1, true, interior(f0, kBand)},
                                          {l0, 2, false, interior(l0, 2 * kBand)},
                                          {f1, 1, true, interior(f1, kBand)}}));
  // Viewer 0's last level: every finer viewport, pushed.
  const auto last = winnersOver(s, 2);
  EXPECT_EQ(last.size(), 4u);
  for (const auto& w : last) EXPECT_TRUE(w.push);
}

// Along the wall's edge a viewport has no seam band: its interior reaches the edge.
TEST(WinnersOver, AnInteriorReachesTheWallsEdge) {
  const ViewerSplit s = split({ViewerGaze{.device = 0, .gaze_x = 0.0, .gaze_y = 0.0},
                               ViewerGaze{.device = 1, .gaze_x = 0.3, .gaze_y = 0.2}});
  // Viewer 0's fovea, in the corner, wins over viewer 1's level 1.
  const Rect f0 = s.groups[0].viewport.rect;
  ASSERT_EQ(f0.x, 0);
  ASSERT_EQ(f0.y, 0);
  const auto w = winnersOver(s, s.groups.size() - 1);
  ASSERT_FALSE(w.empty());
  EXPECT_EQ(w[0].rect, f0);
  EXPECT_EQ(w[0].interior, (Rect{0, 0, f0.width - kBand, f0.height - kBand}));
}

}  // namespace
}  // namespace metawall::wall
