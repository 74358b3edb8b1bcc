#include "metawall/scanout/movie_sink.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "test_support.h"

namespace metawall::scanout {
namespace {

using test::ScratchDir;

struct Probe {
  std::string codec;
  int width = 0, height = 0;
  int frames = 0;
};

// ffprobe as a real process: decodes every frame and reports the stream's codec and size.
std::optional<Probe> probe(const std::filesystem::path& file, std::string* raw) {
  const test::ProcessResult r = test::runProgram(
      {"ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
       "stream=nb_read_frames,width,height,codec_name", "-of", "csv=p=0", file.string()});
  *raw = r.out;
  if (r.exit_code != 0) return std::nullopt;
  // ffprobe prints the fields in its own order: codec_name,width,height,nb_read_frames.
  std::stringstream line(r.out);
  Probe p;
  std::string width, height, frames;
  if (!std::getline(line, p.codec, ',') || !std::getline(line, width, ',') ||
      !std::getline(line, height, ',') || !std::getline(line, frames)) {
    return std::nullopt;
  }
  p.width = std::stoi(width);
  p.height = std::stoi(height);
  p.frames = std::stoi(frames);
  return p;
}

// A moving pattern: a bright square that walks across a gradient.
pixels::TileBuffer movingFrame(int width, int height, int frame) {
  pixels::TileBuffer tile(width, height);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const bool square = x >= frame * 8 && x < frame * 8 + 40 && y >= 60 && y < 100;
      tile.rgbaRow(y)[x] = square
                               ? pixels::packRgba(255, 255, 255)
                               : pixels::packRgba(static_cast<uint8_t>(x), static_cast<uint8_t>(y),
                                                  static_cast<uint8_t>(frame * 8));
    }
  }
  return tile;
}

class MovieSinkTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!test::findProgram("ffprobe")) {
      GTEST_SKIP()
          << "ffprobe is not installed (Debian package ffmpeg; run deploy/install-deps.sh)";
    }
  }

  // 30 frames of one tile of width × height through a tile-source MovieSink; checks that the
  // MP4 appears only at finish() and that ffprobe sees every frame at the padded size.
  void recordTile(int width, int height, int expect_width, int expect_height) {
    ScratchDir dir;
    const auto path = dir / "tile.mp4";
    const wall::WallGeometry geometry = test::makeWall(2, 1, width, height, 6, 0);
    auto sink = MovieSink::open(path, geometry, MovieSource::tile(1, 0), 30);
    ASSERT_TRUE(sink) << sink.error().message();
    EXPECT_EQ((*sink)->writer().encodedWidth(), expect_width);
    EXPECT_EQ((*sink)->writer().encodedHeight(), expect_height);
    const pixels::TileBuffer other = test::solidTile(width, height, 0);
    for (int frame = 1; frame <= 30; ++frame) {
      const pixels::TileBuffer tile = movingFrame(width, height, frame);
      const TileView views[] = {{0, 0, &other}, {1, 0, &tile}};
      ASSERT_TRUE((*sink)->present(static_cast<uint64_t>(frame), views));
    }
    EXPECT_FALSE(std::filesystem::exists(path)) << "the movie must appear only at finish()";
    ASSERT_EQ(test::listDir(dir.path()).size(), 1u);  // the temporary file
    core::Status finished = (*sink)->finish();
    ASSERT_TRUE(finished) << finished.error().message();
    EXPECT_EQ(test::listDir(dir.path()), std::vector<std::string>{"tile.mp4"});
    std::string raw;
    const auto p = probe(path, &raw);
    ASSERT_TRUE(p) << "ffprobe said: " << raw;
    // Debian's FFmpeg has libx264; elsewhere the fallback is another H.264 encoder or mpeg4.
    if ((*sink)->writer().codecName() == "mpeg4") {
      EXPECT_EQ(p->codec, "mpeg4") << raw;
    } else {
      EXPECT_EQ(p->codec, "h264") << raw;
    }
    EXPECT_EQ(p->width, expect_width) << raw;
    EXPECT_EQ(p->height, expect_height) << raw;
    EXPECT_EQ(p->frames, 30) << raw;
    if (width == 320) {
      std::filesystem::copy_file(path, test::artifactDir() / "moving_320x240.mp4",
                                 std::filesystem::copy_options::overwrite_existing);
    }
  }
};

TEST_F(MovieSinkTest, RecordsEveryFrameOfATileAsH264) {
  recordTile(320, 240, 320, 240);
}

TEST_F(MovieSinkTest, PadsOddSizesToEven) {
  recordTile(321, 241, 322, 242);
}

TEST_F(MovieSinkTest, RecordsTheStitchedWallWhenFramesAreComplete) {
  ScratchDir dir;
  const auto path = dir / "wall.mp4";
  const wall::WallGeometry geometry = test::makeWall(2, 2, 64, 48, 5, 3);  // 133 × 99: odd
  auto sink = MovieSink::open(path, geometry, MovieSource::wall(0x303030), 25);
  ASSERT_TRUE(sink) << sink.error().message();
  EXPECT_EQ((*sink)->writer().encodedWidth(), 134);
  EXPECT_EQ((*sink)->writer().encodedHeight(), 100);
  for (uint64_t frame = 1; frame <= 12; ++frame) {
    std::vector<pixels::TileBuffer> tiles;
    for (int i = 0; i < 4; ++i) tiles.push_back(test::patternTile(64, 48, i % 2, i / 2, frame));
    const TileView views[] = {
        {0, 0, &tiles[0]}, {1, 0, &tiles[1]}, {0, 1, &tiles[2]}, {1, 1, &tiles[3]}};
    // Two compositors' halves in two calls; frame 7 loses a tile and is not recorded.
    ASSERT_TRUE((*sink)->present(frame, std::span(views).first(2)));
    if (frame != 7) {
      ASSERT_TRUE((*sink)->present(frame, std::span(views).last(2)));
    }
  }
  ASSERT_TRUE((*sink)->finish());
  EXPECT_EQ((*sink)->writer().framesPushed(), 11);
  std::string raw;
  const auto p = probe(path, &raw);
  ASSERT_TRUE(p) << "ffprobe said: " << raw;
  EXPECT_EQ(p->width, 134) << raw;
  EXPECT_EQ(p->height, 100) << raw;
  EXPECT_EQ(p->frames, 11) << raw;
}

TEST(MovieSink, RejectsFramesOutOfOrder) {
  ScratchDir dir;
  auto sink =
      MovieSink::open(dir / "a.mp4", test::makeWall(1, 1, 32, 32), MovieSource::tile(0, 0), 30);
  ASSERT_TRUE(sink) << sink.error().message();
  const pixels::TileBuffer tile = test::solidTile(32, 32, pixels::packRgba(1, 2, 3));
  const TileView views[] = {{0, 0, &tile}};
  ASSERT_TRUE((*sink)->present(5, views));
  core::Status late = (*sink)->present(3, views);
  ASSERT_FALSE(late);
  EXPECT_NE(late.error().message().find("frame 3 after frame 5"), std::string::npos)
      << late.error().message();
}

TEST(MovieSink, AnUnfinishedMovieLeavesNoFile) {
  ScratchDir dir;
  {
    auto sink =
        MovieSink::open(dir / "a.mp4", test::makeWall(1, 1, 32, 32), MovieSource::tile(0, 0), 30);
    ASSERT_TRUE(sink) << sink.error().message();
    const pixels::TileBuffer tile = test::solidTile(32, 32, pixels::packRgba(1, 2, 3));
    const TileView views[] = {{0, 0, &tile}};
    ASSERT_TRUE((*sink)->present(1, views));
  }
  EXPECT_TRUE(test::listDir(dir.path()).empty());
}

TEST(MovieSink, RejectsATileOutsideTheWallAndABadRate) {
  ScratchDir dir;
  auto outside =
      MovieSink::open(dir / "a.mp4", test::makeWall(2, 1, 32, 32), MovieSource::tile(2, 0), 30);
  ASSERT_FALSE(outside);
  EXPECT_NE(outside.error().message().find("tile c2_r0 is outside"), std::string::npos);
  auto rate = MovieWriter::open(dir / "b.mp4", 32, 32, 0);
  ASSERT_FALSE(rate);
  EXPECT_NE(rate.error().message().find("fps must be in [1, 1000], got 0"), std::string::npos);
  EXPECT_TRUE(test::listDir(dir.path()).empty());
}

TEST(MovieSink, UnwritablePathIsAnErrorNamingTheFile) {
  ScratchDir dir;
  { std::ofstream blocker(dir / "file"); }
  auto sink = MovieWriter::open(dir / "file" / "a.mp4", 32, 32, 30);
  ASSERT_FALSE(sink);
  EXPECT_NE(sink.error().message().find((dir / "file").string()), std::string::npos)
      << sink.error().message();
}

}  // namespace
}  // namespace metawall::scanout
