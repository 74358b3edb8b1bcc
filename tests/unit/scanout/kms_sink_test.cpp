#include "metawall/scanout/kms_sink.h"

#include <gtest/gtest.h>

#include <fmt/format.h>

#include "metawall/scanout/kms_spec.h"

namespace metawall::scanout {
namespace {

TEST(KmsSpec, ParsesConnectorModeAndTile) {
  auto full = parseKmsSpec("HDMI-A-2@1920x1080@60:c1_r0");
  ASSERT_TRUE(full) << full.error().message();
  EXPECT_EQ(full->connector, "HDMI-A-2");
  EXPECT_EQ(full->mode, (ModeSpec{1920, 1080, 60}));
  EXPECT_EQ(full->tile, (TileCoord{1, 0}));

  auto name_only = parseKmsSpec("DP-1");
  ASSERT_TRUE(name_only);
  EXPECT_EQ(*name_only, (KmsSpec{"DP-1", std::nullopt, std::nullopt}));

  auto mode_only = parseKmsSpec("@3840x2160");
  ASSERT_TRUE(mode_only);
  EXPECT_EQ(*mode_only, (KmsSpec{"", ModeSpec{3840, 2160, 0}, std::nullopt}));

  auto empty = parseKmsSpec("");
  ASSERT_TRUE(empty);
  EXPECT_EQ(*empty, KmsSpec{});

  auto tile_only = parseKmsSpec(":c0_r3");
  ASSERT_TRUE(tile_only);
  EXPECT_EQ(*tile_only, (KmsSpec{"", std::nullopt, TileCoord{0, 3}}));
}

TEST(KmsSpec, RejectsBadModesWithTheTextQuoted) {
  for (const char* bad : {"1920", "1920x", "x1080", "1920x1080@", "1920x1080@0", "0x1080",
                          "1920x1080x2", "-5x10", "1920 x1080", "99999x1080", "1920x1080@60hz"}) {
    auto mode = parseModeSpec(bad);
    ASSERT_FALSE(mode) << bad;
    EXPECT_EQ(mode.error().message(),
              fmt::format("bad mode '{}': expected WxH or WxH@HZ, e.g. 1920x1080@60", bad));
  }
  auto ok = parseModeSpec("1280x720@75");
  ASSERT_TRUE(ok);
  EXPECT_EQ(*ok, (ModeSpec{1280, 720, 75}));
}

TEST(KmsSpec, RejectsBadConnectorsAndTiles) {
  auto spaced = parseKmsSpec("HDMI A");
  ASSERT_FALSE(spaced);
  EXPECT_NE(spaced.error().message().find("bad KMS output 'HDMI A'"), std::string::npos);
  auto bad_mode = parseKmsSpec("HDMI-A-1@19x");
  ASSERT_FALSE(bad_mode);
  EXPECT_EQ(bad_mode.error().message(),
            "bad KMS output 'HDMI-A-1@19x': bad mode '19x': expected WxH or WxH@HZ, e.g. "
            "1920x1080@60");
  for (const char* bad : {"HDMI-A-1:tile1", "HDMI-A-1:c1", "HDMI-A-1:c_r1", "HDMI-A-1:c1_r"}) {
    auto tile = parseKmsSpec(bad);
    ASSERT_FALSE(tile) << bad;
    EXPECT_NE(tile.error().message().find("expected c{column}_r{row}"), std::string::npos)
        << tile.error().message();
  }
}

#ifdef METAWALL_HAVE_KMS

TEST(KmsSink, NoDeviceErrorNamesTheDevice) {
  KmsOptions options;
  options.device = "/dev/dri/card-metawall-none";
  auto sink = KmsSink::open(options);
  ASSERT_FALSE(sink);
  EXPECT_EQ(sink.error().message(),
            "no KMS device: /dev/dri/card-metawall-none: No such file or directory");
}

TEST(KmsSink, DefaultDeviceIsCard0) {
  if (std::filesystem::exists("/dev/dri/card0")) {
    GTEST_SKIP() << "this machine has /dev/dri/card0; the no-device error cannot be shown";
  }
  auto sink = KmsSink::open({});
  ASSERT_FALSE(sink);
  EXPECT_EQ(sink.error().message(), "no KMS device: /dev/dri/card0: No such file or directory");
}

TEST(KmsSink, ANonKmsFileIsRefused) {
  KmsOptions options;
  options.device = "/dev/null";
  auto sink = KmsSink::open(options);
  ASSERT_FALSE(sink);
  EXPECT_EQ(sink.error().message().rfind("/dev/null: not a DRM device: ", 0), 0u)
      << sink.error().message();
}

#endif  // METAWALL_HAVE_KMS

}  // namespace
}  // namespace metawall::scanout
