// The data set checks (libs/dataset): which partition a renderer opens, and every manifest it
// must refuse before READY=1.
#include "metawall/dataset/dataset.h"

#include <cmath>
#include <limits>
#include <string>

#include <gtest/gtest.h>

#include "metawall/wall/wall_file.h"

namespace metawall::dataset {
namespace {

const std::string kDemoWall = std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/demo-3x3.textproto";

class DatasetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto w = wall::loadWallFile(kDemoWall);
    ASSERT_TRUE(w) << w.error().message();
    wall = *w;
    // What metawall-prep writes for demo-3x3: three levels, 4 / 1 / 1 renderers.
    m.set_version(2);
    m.set_wall_name(wall.name());
    m.set_wall_fingerprint(wall::wallFingerprint(wall));
    for (int i = 0; i < 3; ++i) {
      m.add_bounds_min(-1.0f - static_cast<float>(i));
      m.add_bounds_max(2.0f);
    }
    const int scales[] = {1, 2, 3};
    for (int k = 0; k < 3; ++k) {
      auto* l = m.add_levels();
      l->set_level(static_cast<uint32_t>(k));
      l->set_scale(static_cast<uint32_t>(scales[k]));
    }
    auto* fov = m.add_layouts();
    fov->set_name("foveated");
    auto* full = m.add_layouts();
    full->set_name("fullres");
    for (uint32_t r = 0; r < 6; ++r) {
      auto* e = fov->add_partitions();
      e->set_renderer_id(r);
      e->set_level(r < 4 ? 0 : r - 3);
      e->set_file("foveated/renderer_0" + std::to_string(r) + ".mwpart");
      auto* f = full->add_partitions();
      f->set_renderer_id(r);
      f->set_file("fullres/renderer_0" + std::to_string(r) + ".mwpart");
    }
  }

  // Expects choosePartition to refuse with `message` in its error.
  void expectRefused(uint32_t renderer, wall::ViewMode mode, const std::string& message) {
    auto c = choosePartition(m, "/data", wall, renderer, mode);
    ASSERT_FALSE(c) << "accepted " << c->path;
    EXPECT_NE(c.error().message().find(message), std::string::npos) << c.error().message();
    EXPECT_TRUE(c.error().message().starts_with("/data/manifest.textproto: "))
        << c.error().message();
  }

  v1::WallFile wall;
  v1::DatasetManifest m;
};

TEST_F(DatasetTest, PicksTheRenderersPartitionInTheModesLayout) {
  auto c = choosePartition(m, "/data", wall, 5, wall::ViewMode::kFoveated);
  ASSERT_TRUE(c) << c.error().message();
  EXPECT_EQ(c->path, "/data/foveated/renderer_05.mwpart");
  EXPECT_EQ(c->entry.level(), 2u);
  EXPECT_DOUBLE_EQ(c->bounds.min.z, -3.0);
  EXPECT_DOUBLE_EQ(c->bounds.max.x, 2.0);
  auto f = choosePartition(m, "/data", wall, 5, wall::ViewMode::kFullres);
  ASSERT_TRUE(f) << f.error().message();
  EXPECT_EQ(f->path, "/data/fullres/renderer_05.mwpart");
  EXPECT_EQ(f->entry.level(), 0u);
}

TEST(DatasetLayoutTest, ViewModesMapOntoThePartitionFilesOnDiskLayoutCodes) {
  // The partition file format stores the layout as a number; these must never change.
  EXPECT_EQ(partitionLayout(wall::ViewMode::kFoveated), 0u);
  EXPECT_EQ(partitionLayout(wall::ViewMode::kFullres), 1u);
  EXPECT_EQ(partitionLayout(wall::ViewMode::kFoveated), mesh::kLayoutFoveated);
  EXPECT_EQ(partitionLayout(wall::ViewMode::kFullres), mesh::kLayoutFullres);
}

TEST_F(DatasetTest, RefusesAnotherFormatVersion) {
  m.set_version(3);
  expectRefused(0, wall::ViewMode::kFoveated, "manifest version 3, this build reads 2");
  m.set_version(1);
  expectRefused(0, wall::ViewMode::kFoveated,
                "predates the cluster LOD hierarchy, run metawall-prep again");
}

TEST_F(DatasetTest, RefusesADataSetMadeForAnotherWall) {
  m.set_wall_fingerprint(m.wall_fingerprint() ^ 1);
  expectRefused(0, wall::ViewMode::kFoveated, "data set made for wall 'demo-3x3'");
}

TEST_F(DatasetTest, RefusesUnusableBounds) {
  m.set_bounds_min(1, std::numeric_limits<float>::quiet_NaN());
  expectRefused(0, wall::ViewMode::kFoveated, "model bounds axis 1");
  m.set_bounds_min(1, 5.0f);  // above the maximum
  expectRefused(0, wall::ViewMode::kFoveated, "model bounds axis 1");
  m.clear_bounds_max();
  expectRefused(0, wall::ViewMode::kFoveated, "3 values each, got 3 and 0");
}

TEST_F(DatasetTest, RefusesAPyramidThatIsNotTheWalls) {
  m.mutable_levels(2)->set_scale(4);
  expectRefused(0, wall::ViewMode::kFoveated, "level 2 has scale 4 in the data set, 3 in the wall");
  m.mutable_levels()->RemoveLast();
  expectRefused(0, wall::ViewMode::kFoveated, "the data set has 2 levels, the wall 3");
}

TEST_F(DatasetTest, RefusesMissingLayoutsAndRenderers) {
  m.mutable_layouts(1)->set_name("baseline");
  expectRefused(0, wall::ViewMode::kFullres,
                "no layout 'fullres' (the data set has: foveated, baseline)");
  m.mutable_layouts(0)->mutable_partitions()->DeleteSubrange(3, 1);
  expectRefused(3, wall::ViewMode::kFoveated, "layout 'foveated' has no partition for renderer 3");
  m.mutable_layouts(0)->mutable_partitions(0)->set_renderer_id(1);
  expectRefused(1, wall::ViewMode::kFoveated, "lists renderer 1 twice");
}

TEST_F(DatasetTest, RefusesEntriesOfTheWrongLevel) {
  m.mutable_layouts(0)->mutable_partitions(5)->set_level(3);
  expectRefused(5, wall::ViewMode::kFoveated, "is of level 3, the pyramid has 3 levels");
  m.mutable_layouts(1)->mutable_partitions(2)->set_level(1);
  expectRefused(2, wall::ViewMode::kFullres, "fullres partition is of level 1, not 0");
}

TEST_F(DatasetTest, RefusesPartitionPathsOutsideTheDataSet) {
  for (const char* bad : {"../elsewhere.mwpart", "/etc/passwd", "foveated/../../x.mwpart", ""}) {
    m.mutable_layouts(0)->mutable_partitions(0)->set_file(bad);
    expectRefused(0, wall::ViewMode::kFoveated, "is not a path inside the data set");
  }
}

// metawall-prep --node: renderers 0..2 on render-a, 3..5 on render-b, and a data set of
// render-a's partitions only.
TEST_F(DatasetTest, NodeDataSetServesItsNodesRenderersAndNamesTheNodeToAnyOther) {
  for (auto& r : *wall.mutable_renderers()) r.set_host(r.id() < 3 ? "render-a" : "render-b");
  m.add_nodes("render-a");
  for (auto& layout : *m.mutable_layouts()) {
    layout.mutable_partitions()->DeleteSubrange(3, 3);
  }
  for (uint32_t r = 0; r < 3; ++r) {
    for (auto mode : {wall::ViewMode::kFoveated, wall::ViewMode::kFullres}) {
      auto c = choosePartition(m, "/data", wall, r, mode);
      ASSERT_TRUE(c) << c.error().message();
      EXPECT_EQ(c->entry.renderer_id(), r);
    }
  }
  for (auto mode : {wall::ViewMode::kFoveated, wall::ViewMode::kFullres}) {
    expectRefused(4, mode,
                  "data set /data was written for node render-a and has no partition for "
                  "renderer 4, which runs on host render-b: give this renderer the data set of "
                  "its own node or the whole wall's");
    PartitionRefusal why = PartitionRefusal::kOther;
    EXPECT_FALSE(choosePartition(m, "/data", wall, 4, mode, &why));
    EXPECT_EQ(why, PartitionRefusal::kOtherNode);
  }
  m.add_nodes("render-c");
  expectRefused(3, wall::ViewMode::kFoveated, "written for nodes render-a, render-c");
  // The wall's other checks come first: a node's data set of another wall says that.
  m.set_wall_fingerprint(m.wall_fingerprint() ^ 1);
  expectRefused(4, wall::ViewMode::kFoveated, "data set made for wall 'demo-3x3'");
}

TEST_F(DatasetTest, WholeWallDataSetWithoutARenderersEntryIsBrokenNotAnotherNodes) {
  m.mutable_layouts(0)->mutable_partitions()->DeleteSubrange(3, 1);
  PartitionRefusal why = PartitionRefusal::kOtherNode;
  auto c = choosePartition(m, "/data", wall, 3, wall::ViewMode::kFoveated, &why);
  ASSERT_FALSE(c);
  EXPECT_EQ(why, PartitionRefusal::kOther);
  EXPECT_EQ(c.error().message().find("--node"), std::string::npos) << c.error().message();
  EXPECT_EQ(describeCoverage(m), "the whole wall");
}

TEST_F(DatasetTest, RendererHostDefaultsToTheWallFilesDefault) {
  v1::Renderer r;
  EXPECT_EQ(rendererHost(r), "127.0.0.1");
  r.set_host("render-a");
  EXPECT_EQ(rendererHost(r), "render-a");
}

TEST_F(DatasetTest, CheckManifestMakesTheRendererIndependentChecks) {
  auto b = checkManifest(m, "/data", wall, wall::ViewMode::kFoveated);
  ASSERT_TRUE(b) << b.error().message();
  EXPECT_DOUBLE_EQ(b->min.y, -2.0);
  m.mutable_levels()->RemoveLast();
  // The pyramid matters to the foveated layout only.
  EXPECT_FALSE(checkManifest(m, "/data", wall, wall::ViewMode::kFoveated));
  EXPECT_TRUE(checkManifest(m, "/data", wall, wall::ViewMode::kFullres));
  m.set_version(1);
  auto v = checkManifest(m, "/data", wall, wall::ViewMode::kFullres);
  ASSERT_FALSE(v);
  EXPECT_NE(v.error().message().find("/data/manifest.textproto: manifest version 1"),
            std::string::npos)
      << v.error().message();
}

}  // namespace
}  // namespace metawall::dataset
