// Bad input: a partition that is truncated, has the wrong magic or version, or was made for
// another wall, and requests that cannot be drawn, give clear errors and render nothing.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "render_fixture.h"

namespace metawall::render {
namespace {

std::string readAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

class BadInput : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_NE(testing::sharedContext(), nullptr);
    path_ = testing::writePartitions(dir_, lod_, 1, 64)[0];
    bytes_ = readAll(path_);
    ASSERT_GT(bytes_.size(), sizeof(mesh::PartitionFileHeader));
    // A sentinel image: a failed render must leave it as it is.
    sentinel_ = pixels::ViewportImage(3, 2);
    sentinel_.set(1, 1, 0x12345678, 42);
  }

  // Renders `file` through renderPartitionFile and expects an error containing `expected`.
  void expectRefused(const std::string& file, const std::string& expected,
                     const PartitionExpectation& expectation = {}) {
    pixels::ViewportImage out = sentinel_;
    auto stats = renderPartitionFile(file, wall_.wholeWall(), out, expectation);
    ASSERT_FALSE(stats.ok()) << "rendered " << stats->triangles_drawn << " triangles";
    EXPECT_NE(stats.error().message().find(expected), std::string::npos) << stats.error().message();
    EXPECT_NE(stats.error().message().find(file), std::string::npos) << stats.error().message();
    EXPECT_EQ(out.width(), 3);
    EXPECT_EQ(out.rgba()[4], 0x12345678u);
    EXPECT_EQ(out.depth()[4], 42u);
  }

  const mesh::TriangleMesh& lod_ = testing::syntheticMesh("engine", 5'000);
  testing::TestWall wall_{lod_};
  metawall::testing::TempDir dir_;
  std::string path_, bytes_;
  pixels::ViewportImage sentinel_;
};

TEST_F(BadInput, GoodFileRendersThroughTheOneShotEntryPoint) {
  pixels::ViewportImage out;
  auto stats = renderPartitionFile(path_, wall_.wholeWall(), out,
                                   {.wall_fingerprint = testing::kTestFingerprint});
  ASSERT_TRUE(stats.ok()) << stats.error().message();
  EXPECT_GT(stats->triangles_drawn, 0u);
  EXPECT_GT(testing::drawnPixels(out), 100u);
  // The one-shot context is gone and the shared one is current again.
  pixels::ViewportImage again;
  EXPECT_GT(testing::renderFile(path_, wall_.wholeWall(), again).triangles_drawn, 0u);
}

TEST_F(BadInput, RejectsTruncatedPartition) {
  for (size_t size : {size_t{0}, size_t{7}, size_t{100}, sizeof(mesh::PartitionFileHeader),
                      bytes_.size() / 2, bytes_.size() - 1}) {
    SCOPED_TRACE(::testing::Message() << "cut to " << size << " bytes");
    const std::string file = metawall::testing::writeFile(dir_.file("cut.mwpart"),
                                                          std::string_view(bytes_).substr(0, size));
    pixels::ViewportImage out = sentinel_;
    auto stats = renderPartitionFile(file, wall_.wholeWall(), out);
    ASSERT_FALSE(stats.ok());
    EXPECT_NE(stats.error().message().find(file), std::string::npos) << stats.error().message();
    EXPECT_EQ(out.rgba()[4], 0x12345678u);
  }
  std::string longer = bytes_ + "x";
  expectRefused(metawall::testing::writeFile(dir_.file("long.mwpart"), longer), "trailing bytes");
}

TEST_F(BadInput, RejectsWrongMagic) {
  std::string bad = bytes_;
  bad[0] = 'X';
  expectRefused(metawall::testing::writeFile(dir_.file("magic.mwpart"), bad), "magic");
}

TEST_F(BadInput, RejectsWrongVersion) {
  std::string bad = bytes_;
  const uint32_t version = mesh::kPartitionFormatVersion + 1;
  std::memcpy(bad.data() + offsetof(mesh::PartitionFileHeader, version), &version, 4);
  expectRefused(metawall::testing::writeFile(dir_.file("version.mwpart"), bad),
                "version " + std::to_string(version));
}

TEST_F(BadInput, RefusesAPartitionOfTheOldFormatSayingToRunPrepAgain) {
  std::string old = bytes_;
  const uint32_t version = 1;
  std::memcpy(old.data() + offsetof(mesh::PartitionFileHeader, version), &version, 4);
  expectRefused(metawall::testing::writeFile(dir_.file("old.mwpart"), old),
                "run metawall-prep again");
}

TEST_F(BadInput, RejectsPartitionMadeForAnotherWall) {
  expectRefused(path_, "another wall", {.wall_fingerprint = testing::kTestFingerprint + 1});
  // The renderer refuses it too, before uploading anything.
  auto file = mesh::PartitionFile::open(path_);
  ASSERT_TRUE(file.ok());
  auto renderer = PartitionRenderer::create(*testing::sharedContext(), *file,
                                            {.wall_fingerprint = 1, .level = 0});
  ASSERT_FALSE(renderer.ok());
  EXPECT_NE(renderer.error().message().find("fingerprint"), std::string::npos);
  // And a partition of another renderer or level.
  EXPECT_NE(checkPartition(file->view().info, {.renderer_id = 5})
                .error()
                .message()
                .find("renderer 0, want renderer 5"),
            std::string::npos);
  EXPECT_FALSE(checkPartition(file->view().info, {.level = 1}).ok());
  EXPECT_FALSE(checkPartition(file->view().info, {.layout = mesh::kLayoutFullres}).ok());
  EXPECT_TRUE(checkPartition(file->view().info, {.wall_fingerprint = testing::kTestFingerprint,
                                                 .layout = mesh::kLayoutFoveated,
                                                 .level = 0,
                                                 .renderer_id = 0})
                  .ok());
}

TEST_F(BadInput, RejectsMissingFile) {
  expectRefused(dir_.file("none.mwpart"), "cannot open");
}

TEST_F(BadInput, RejectsRequestsThatCannotBeDrawn) {
  auto file = mesh::PartitionFile::open(path_);
  ASSERT_TRUE(file.ok());
  auto renderer = PartitionRenderer::create(*testing::sharedContext(), *file);
  ASSERT_TRUE(renderer.ok()) << renderer.error().message();
  auto refuse = [&](ViewRequest r, const std::string& expected) {
    pixels::ViewportImage out = sentinel_;
    auto stats = (*renderer)->render(r, out);
    ASSERT_FALSE(stats.ok());
    EXPECT_NE(stats.error().message().find(expected), std::string::npos) << stats.error().message();
    EXPECT_EQ(out.rgba()[4], 0x12345678u);
  };
  ViewRequest r = wall_.wholeWall();
  r.width = 0;
  refuse(r, "viewport 0x");
  r = wall_.wholeWall();
  r.placement.scale = 0;
  refuse(r, "scale 0");
  r = wall_.wholeWall();
  r.frustum.near_plane = 0;
  refuse(r, "not a perspective frustum");
  r = wall_.wholeWall();
  r.model_view[3][0] = NAN;
  refuse(r, "model-view");
  r = wall_.wholeWall();
  r.model_view = glm::dmat4(0.0);
  refuse(r, "model-view");
  // Still fine afterwards.
  pixels::ViewportImage out;
  EXPECT_TRUE((*renderer)->render(wall_.wholeWall(), out).ok());
}

}  // namespace
}  // namespace metawall::render
