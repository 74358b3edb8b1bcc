#include "metawall/wall/wall_file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <set>
#include <string>

#include "metawall/wall/roles.h"

namespace metawall::wall {
namespace {

const std::string kWalls = std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/";

// A small valid wall; tests break one thing at a time.
constexpr std::string_view kValid = R"(name: "t"
columns: 2
rows: 1
tile_width_px: 64
tile_height_px: 48
width_m: 1.0
height_m: 0.4
viewer_distance_m: 1.5
renderers { id: 0 }
renderers { id: 1 }
compositors { id: 0 listen: "127.0.0.1:7000" tiles { column: 0 row: 0 } tiles { column: 1 row: 0 } }
)";

std::string replace(std::string_view text, std::string_view from, std::string_view to) {
  std::string s(text);
  const size_t at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) s.replace(at, from.size(), to);
  return s;
}

std::string errorOf(std::string_view text) {
  auto r = parseWallFile(text, "w.textproto");
  EXPECT_FALSE(r.ok()) << "expected an error for:\n" << text;
  return r.ok() ? std::string() : r.error().message();
}

// Every wall in deploy/walls, so that a new example cannot ship broken.
TEST(WallFile, LoadsEveryExampleWall) {
  std::set<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(kWalls)) {
    if (entry.path().extension() != ".textproto") continue;
    auto wall = loadWallFile(entry.path().string());
    ASSERT_TRUE(wall.ok()) << wall.error().message();
    EXPECT_EQ(wall->name(), entry.path().stem().string());
    names.insert(wall->name());
  }
  for (const char* name : {"demo-3x3", "paper-3x3", "ccv-5x2"}) EXPECT_TRUE(names.contains(name));
}

TEST(WallFile, PaperWallHasTheTableOneSetup) {
  auto wall = loadWallFile(kWalls + "paper-3x3.textproto");
  ASSERT_TRUE(wall.ok()) << wall.error().message();
  EXPECT_EQ(wall->renderers_size(), 10);
  EXPECT_EQ(wall->compositors_size(), 9);
  EXPECT_EQ(wallWidthPx(*wall), 3072u);
  EXPECT_EQ(wallHeightPx(*wall), 2304u);
  EXPECT_EQ(levelScales(*wall), (std::vector<uint32_t>{1, 2, 3}));
}

TEST(WallFile, FillsDefaults) {
  auto wall = parseWallFile(kValid, "w.textproto");
  ASSERT_TRUE(wall.ok()) << wall.error().message();
  EXPECT_EQ(wall->border_band_px(), kDefaultBorderBandPx);
  EXPECT_EQ(wall->frames_in_flight(), kDefaultFramesInFlight);
  EXPECT_EQ(wall->frame_deadline_ms(), kDefaultFrameDeadlineMs);
  EXPECT_EQ(wall->stated().stale_after_ms(), kDefaultStaleAfterMs);
  EXPECT_EQ(wall->renderers(0).host(), "127.0.0.1");
  EXPECT_EQ(levelScales(*wall), (std::vector<uint32_t>{1, 2}));
  EXPECT_EQ(wall->lod(), v1::LOD_CLUSTER);
  EXPECT_EQ(wall->fovea_tau_px(), kDefaultFoveaTauPx);
  EXPECT_EQ(wall->target_frame_ms(), 0.0);
  EXPECT_EQ(wall->quality_floor(), kDefaultQualityFloor);
  EXPECT_EQ(wall->max_triangles_per_px(), kDefaultMaxTrianglesPerPx);
}

TEST(WallFile, LodAndGovernorFieldsOutOfRangeNameTheirLine) {
  const std::string head = "viewer_distance_m: 1.5";
  EXPECT_EQ(errorOf(replace(kValid, head, head + "\nfovea_tau_px: -1")),
            "w.textproto:9:1: fovea_tau_px: -1 must be in (0, 64] pixels");
  EXPECT_EQ(errorOf(replace(kValid, head, head + "\ntarget_frame_ms: 70000")),
            "w.textproto:9:1: target_frame_ms: 70000 must be in [0, 60000] ms (0: no governor)");
  EXPECT_EQ(errorOf(replace(kValid, head, head + "\nquality_floor: 1.5")),
            "w.textproto:9:1: quality_floor: 1.5 must be in (0, 1]");
  EXPECT_EQ(errorOf(replace(kValid, head, head + "\nmax_triangles_per_px: -2")),
            "w.textproto:9:1: max_triangles_per_px: -2 must be in (0, 64] triangles per pixel");
  EXPECT_EQ(
      errorOf(replace(kValid, head, head + "\ngaze_prediction { enabled: true lead_ms: 2000 }")),
      "w.textproto:9:1: gaze_prediction.lead_ms: 2000 must be in [0, 1000] ms (0: measured)");
  EXPECT_EQ(errorOf(replace(kValid, head, head + "\nmax_viewers: 5")),
            "w.textproto:9:1: max_viewers: 5 viewers, at most 4");
  auto viewers = parseWallFile(replace(kValid, head, head + "\nmax_viewers: 3"), "w.textproto");
  ASSERT_TRUE(viewers.ok()) << viewers.error().message();
  EXPECT_EQ(viewers->max_viewers(), 3u);
  EXPECT_EQ(parseWallFile(kValid, "w.textproto")->max_viewers(), 1u);
  EXPECT_EQ(errorOf(std::string(kValid) + "roles { viewers: 2 viewers: 2 }\n"),
            "w.textproto:12:20: roles.viewers: device 2 is listed twice");
  auto exact = parseWallFile(replace(kValid, head, head + "\nlod: LOD_EXACT"), "w.textproto");
  ASSERT_TRUE(exact.ok()) << exact.error().message();
  EXPECT_EQ(exact->lod(), v1::LOD_EXACT);
}

TEST(WallFile, MissingFieldNamesFileAndField) {
  const std::string e = errorOf(replace(kValid, "tile_width_px: 64\n", ""));
  EXPECT_EQ(e, "w.textproto: tile_width_px: required field is missing");
}

TEST(WallFile, OutOfRangeFieldNamesLineAndColumn) {
  EXPECT_EQ(errorOf(replace(kValid, "tile_width_px: 64", "tile_width_px: 0")),
            "w.textproto:4:1: tile_width_px: 0 is outside 16..16384");
  EXPECT_EQ(errorOf(replace(kValid, "columns: 2", "columns: 65")),
            "w.textproto:2:1: columns: 65 is outside 1..64");
  EXPECT_EQ(errorOf(replace(kValid, "width_m: 1.0", "width_m: -1")),
            "w.textproto:6:1: width_m: -1 must be a finite number > 0");
  EXPECT_EQ(errorOf(replace(kValid, "viewer_distance_m: 1.5", "viewer_distance_m: nan")),
            "w.textproto:8:1: viewer_distance_m: nan must be a finite number > 0");
}

TEST(WallFile, DuplicatedSingularFieldIsAParseError) {
  const std::string e = errorOf(replace(kValid, "rows: 1\n", "rows: 1\nrows: 2\n"));
  EXPECT_NE(e.find("w.textproto:4:"), std::string::npos) << e;
  EXPECT_NE(e.find("rows"), std::string::npos) << e;
}

TEST(WallFile, DuplicatedRendererIdNamesBothPlaces) {
  EXPECT_EQ(errorOf(replace(kValid, "renderers { id: 1 }", "renderers { id: 0 }")),
            "w.textproto:10:13: renderers[1].id: 0 is duplicated (first at w.textproto:9:13)");
}

TEST(WallFile, RendererIdOutOfRange) {
  EXPECT_EQ(errorOf(replace(kValid, "renderers { id: 1 }", "renderers { id: 5 }")),
            "w.textproto:10:13: renderers[1].id: 5 is outside 0..1");
}

TEST(WallFile, TooFewRenderersForTheLevels) {
  const std::string e = errorOf(replace(kValid, "renderers { id: 1 }\n", ""));
  EXPECT_NE(e.find("1 renderers for 2 levels"), std::string::npos) << e;
}

// A wall that validates must also be one its machines can run: a compositor of 64x64 tiles of
// 16384^2 pixels would allocate until it aborts, 10,000 renderers would be 10,000 processes.
TEST(WallFile, WallsBeyondWhatTheMachinesTakeAreRefusedBeforeAnythingRuns) {
  std::string big = replace(kValid, "tile_width_px: 64", "tile_width_px: 16384");
  big = replace(big, "tile_height_px: 48", "tile_height_px: 16384");
  EXPECT_EQ(errorOf(big),
            "w.textproto:11:1: compositors[0].tiles: 2 tiles of 16384x16384 are 512 Mpx a frame, "
            "1536 Mpx in its ring of 3 frames (frames_in_flight + 1), more than one compositor "
            "holds (768 Mpx): give the tiles to more compositors");
  // The ring holds frames_in_flight + 1 frames: tiles that fit at the default 2 frames in flight
  // (192 Mpx) are refused at 16 (1088 Mpx), with the other way out named.
  std::string wide = replace(kValid, "tile_width_px: 64", "tile_width_px: 8192");
  wide = replace(wide, "tile_height_px: 48", "tile_height_px: 4096");
  EXPECT_TRUE(parseWallFile(wide, "w.textproto").ok());
  EXPECT_EQ(
      errorOf(replace(wide, "renderers { id: 0 }", "frames_in_flight: 16\nrenderers { id: 0 }")),
      "w.textproto:12:1: compositors[0].tiles: 2 tiles of 8192x4096 are 64 Mpx a frame, "
      "1088 Mpx in its ring of 17 frames (frames_in_flight + 1), more than one compositor "
      "holds (768 Mpx): give the tiles to more compositors or lower frames_in_flight");

  std::string renderers;
  for (uint32_t i = 0; i <= kMaxRenderers; ++i) {
    renderers += "renderers { id: " + std::to_string(i) + " }\n";
  }
  const std::string many = replace(kValid, "renderers { id: 0 }\nrenderers { id: 1 }\n", renderers);
  const std::string e = errorOf(many);
  EXPECT_NE(e.find("renderers: 1025 renderers, at most 1024 (one process each)"), std::string::npos)
      << e;
  EXPECT_NE(e.find("w.textproto:1033:"), std::string::npos) << e;  // the first one too many

  std::string levels;
  for (uint32_t i = 1; i <= kMaxLevels + 1; ++i)
    levels += "levels { scale: " + std::to_string(i) + " }\n";
  const std::string deep = replace(kValid, "renderers { id: 0 }", levels + "renderers { id: 0 }");
  const std::string le = errorOf(deep);
  EXPECT_NE(le.find("levels: 17 levels, at most 16"), std::string::npos) << le;
}

TEST(WallFile, TileOutOfRangeAndDuplicatedAndMissing) {
  EXPECT_EQ(errorOf(replace(kValid, "tiles { column: 1 row: 0 }", "tiles { column: 2 row: 0 }")),
            "w.textproto:11:81: compositors[0].tiles[1].column: 2 is outside 0..1");
  EXPECT_EQ(
      errorOf(replace(kValid, "tiles { column: 1 row: 0 }", "tiles { column: 0 row: 0 }")),
      "w.textproto:11:73: compositors[0].tiles[1]: tile c0_r0 is listed twice by compositor 0 "
      "(first at w.textproto:11:46)");
  EXPECT_EQ(errorOf(replace(kValid, " tiles { column: 1 row: 0 }", "")),
            "w.textproto: compositors: tile c1_r0 belongs to no compositor: every tile needs one");
}

TEST(WallFile, TileOfTwoCompositorsNamesTheTileAndBoth) {
  const std::string two =
      std::string(kValid) +
      "compositors { id: 1 listen: \"127.0.0.1:7001\" tiles { column: 1 row: 0 } }\n";
  EXPECT_EQ(errorOf(two),
            "w.textproto:12:46: compositors[1].tiles[0]: tile c1_r0 is owned by compositors 0 (at "
            "w.textproto:11:73) and 1: give it to one");
}

TEST(WallFile, TilesWithoutACompositorAreAllNamed) {
  std::string wide = replace(kValid, "columns: 2", "columns: 12");
  wide = replace(wide, "width_m: 1.0", "width_m: 6.0");
  wide = replace(wide, "rows: 1", "rows: 2");
  wide += "levels { scale: 1 }\nlevels { scale: 12 }\n";  // two levels for the two renderers
  EXPECT_EQ(errorOf(wide),
            "w.textproto: compositors: tiles c2_r0, c3_r0, c4_r0, c5_r0, c6_r0, c7_r0, c8_r0, "
            "c9_r0 and 14 more belong to no compositor: every tile needs one");
  std::string two_missing = replace(kValid, "rows: 1", "rows: 2");
  two_missing = replace(two_missing, "height_m: 0.4", "height_m: 0.8");
  EXPECT_EQ(errorOf(two_missing),
            "w.textproto: compositors: tiles c0_r1, c1_r1 belong to no compositor: every tile "
            "needs one");
}

TEST(WallFile, TwoDaemonsOnOneAddressNameBothFields) {
  const std::string base(kValid);
  // A compositor on stated's metrics address.
  EXPECT_EQ(errorOf(base + "stated { udp: \"127.0.0.1:7100\" http: \"127.0.0.1:7000\" }\n"),
            "w.textproto:11:21: compositors[0].listen: 127.0.0.1:7000 is also the address of "
            "stated.http (at w.textproto:12:32): only one listener can bind it");
  // stated's query port on its own metrics port.
  EXPECT_EQ(errorOf(base + "stated { query: \"tcp:127.0.0.1:7100\" http: \"127.0.0.1:7100\" }\n"),
            "w.textproto:12:38: stated.http: 127.0.0.1:7100 is also the address of stated.query "
            "(at w.textproto:12:10): only one listener can bind it");
  // A compositor's metrics on its own listen port: metrics are served on the listen host.
  EXPECT_EQ(errorOf(replace(kValid, "listen: \"127.0.0.1:7000\"",
                            "listen: \"127.0.0.1:7000\" metrics_port: 7000")),
            "w.textproto:11:46: compositors[0].metrics_port: 127.0.0.1:7000 is also the address "
            "of compositors[0].listen (at w.textproto:11:21): only one listener can bind it");
  // Two renderers on one host with one metrics port; host names compare case-insensitively.
  EXPECT_EQ(errorOf(replace(replace(kValid, "renderers { id: 0 }",
                                    "renderers { id: 0 host: \"node1\" metrics_port: 9100 }"),
                            "renderers { id: 1 }",
                            "renderers { id: 1 host: \"NODE1\" metrics_port: 9100 }")),
            "w.textproto:10:33: renderers[1].metrics_port: NODE1:9100 is also the address of "
            "renderers[0].metrics_port (at w.textproto:9:33): only one listener can bind it");
  // A renderer's metrics on the compositor's listen address.
  EXPECT_NE(
      errorOf(replace(kValid, "renderers { id: 1 }", "renderers { id: 1 metrics_port: 7000 }"))
          .find("renderers[1].metrics_port: 127.0.0.1:7000 is also the address of "
                "compositors[0].listen"),
      std::string::npos);
}

TEST(WallFile, AddressesMayShareOnlyWhatTheKernelKeepsApart) {
  // Port 0 is picked by the kernel; another host, or UDP against TCP, is another address.
  std::string ok = replace(kValid, "renderers { id: 0 }",
                           "renderers { id: 0 host: \"node2\" metrics_port: 7000 }");
  ok = replace(ok, "listen: \"127.0.0.1:7000\"", "listen: \"127.0.0.1:7000\" metrics_port: 0");
  ok += "stated { udp: \"127.0.0.1:7000\" query: \"tcp:127.0.0.1:0\" http: \"127.0.0.1:0\" }\n";
  auto wall = parseWallFile(ok, "w.textproto");
  EXPECT_TRUE(wall.ok()) << wall.error().message();
  // A query on a unix socket has no port.
  auto unix_query = parseWallFile(
      std::string(kValid) + "stated { query: \"unix:/run/q\" http: \"127.0.0.1:7100\" }\n",
      "w.textproto");
  EXPECT_TRUE(unix_query.ok()) << unix_query.error().message();
}

TEST(WallFile, LevelsMustGrowAndCoverTheWall) {
  const std::string base(kValid);
  EXPECT_NE(errorOf(base + "levels { scale: 2 }\nlevels { scale: 2 }\n")
                .find("levels[1].scale: 2 must be larger than the previous level's 2"),
            std::string::npos);
  EXPECT_NE(errorOf(base + "levels { scale: 1 }\n").find("must cover the wall"), std::string::npos);
  EXPECT_NE(errorOf(base + "levels { scale: 1 }\nlevels { scale: 2 lod_fraction: 1.5 }\n")
                .find("levels[1].lod_fraction: 1.5 is outside (0, 1]"),
            std::string::npos);
  EXPECT_NE(errorOf(base + "levels { scale: 1 lod_fraction: 0.5 }\nlevels { scale: 2 }\n")
                .find("levels[0].lod_fraction: 0.5 must be 1"),
            std::string::npos);
  EXPECT_NE(errorOf(base + "levels { lod_fraction: 0.5 }\n").find("levels[0].scale: required"),
            std::string::npos);
}

TEST(WallFile, BadAddressesAreRefused) {
  const std::string base(kValid);
  EXPECT_NE(errorOf(base + "stated { udp: \"localhost\" }\n")
                .find("stated.udp: 'localhost' is not HOST:PORT"),
            std::string::npos);
  EXPECT_NE(errorOf(base + "stated { query: \"udp:1.2.3.4:5\" }\n").find("stated.query"),
            std::string::npos);
  EXPECT_NE(
      errorOf(replace(kValid, "127.0.0.1:7000", "127.0.0.1:70000")).find("no port in 0..65535"),
      std::string::npos);
}

TEST(WallFile, UsbPointersNeedIdsAndKind) {
  const std::string base(kValid);
  EXPECT_NE(errorOf(base + "usb_pointers { vendor_id: 0x46d product_id: 0xc077 device_id: 9 }\n")
                .find("usb_pointers[0].kind"),
            std::string::npos);
  EXPECT_NE(errorOf(base + "usb_pointers { vendor_id: 0x46d device_id: 9 kind: RELATIVE_MOUSE }\n")
                .find("usb_pointers[0].product_id: required"),
            std::string::npos);
  EXPECT_NE(
      errorOf(
          base +
          "usb_pointers { vendor_id: 0x46d product_id: 1 device_id: 9 kind: RELATIVE_MOUSE }\n"
          "usb_pointers { vendor_id: 0x46d product_id: 2 device_id: 9 kind: ABSOLUTE_POINTER }\n")
          .find("usb_pointers[1].device_id: 9 is duplicated"),
      std::string::npos);
}

TEST(WallFile, UnknownFieldAndGarbageAreParseErrors) {
  const std::string e = errorOf(std::string(kValid) + "colour: 3\n");
  EXPECT_NE(e.find("w.textproto:12:"), std::string::npos) << e;
  EXPECT_EQ(e.find("did you mean"), std::string::npos) << e;  // nothing within two edits
  EXPECT_FALSE(parseWallFile("\x01\x02 {{{", "g.textproto").ok());
}

TEST(WallFile, MistypedFieldGetsTheNearestName) {
  EXPECT_EQ(errorOf(replace(kValid, "columns: 2", "colums: 2")),
            "w.textproto:2:7: Message type \"metawall.v1.WallFile\" has no field named "
            "\"colums\"; did you mean \"columns\"?");
  // In a nested message the candidates are that message's fields.
  EXPECT_EQ(errorOf(replace(kValid, "listen:", "lisetn:")),
            "w.textproto:11:27: Message type \"metawall.v1.Compositor\" has no field named "
            "\"lisetn\"; did you mean \"listen\"?");
  EXPECT_NE(errorOf(replace(kValid, "tile_height_px: 48", "tile_hieght_px: 48"))
                .find("; did you mean \"tile_height_px\"?"),
            std::string::npos);
}

TEST(WallFile, MissingFileNamesThePath) {
  auto r = loadWallFile("/nonexistent/wall.textproto");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message().find("/nonexistent/wall.textproto: cannot open"),
            std::string::npos);
}

TEST(WallFile, FingerprintIgnoresAddressesButNotGeometry) {
  auto a = parseWallFile(kValid, "a");
  auto b = parseWallFile(replace(kValid, "127.0.0.1:7000", "127.0.0.1:7001"), "b");
  auto c = parseWallFile(replace(kValid, "tile_width_px: 64", "tile_width_px: 65"), "c");
  ASSERT_TRUE(a && b && c);
  EXPECT_EQ(wallFingerprint(*a), wallFingerprint(*b));
  EXPECT_NE(wallFingerprint(*a), wallFingerprint(*c));
}

}  // namespace
}  // namespace metawall::wall

namespace metawall::wall {
namespace {

// Roles list device ids once each, at most 16; a head frame's axes name every wall axis once.
TEST(WallFile, RolesAndTheHeadFrameAreChecked) {
  const std::string roles = std::string(kValid) + "roles { gaze: 9 gaze: 7 head: 20 }\n" +
                            "head_frame { origin_z_m: 0.5 axes: \"x,-z,y\" }\n";
  auto ok = parseWallFile(roles, "w.textproto");
  ASSERT_TRUE(ok.ok()) << ok.error().message();
  EXPECT_EQ(ok->roles().gaze_size(), 2);
  EXPECT_EQ(errorOf(std::string(kValid) + "roles { gaze: 9 gaze: 7 gaze: 9 }\n"),
            "w.textproto:12:25: roles.gaze: device 9 is listed twice");
  std::string many = std::string(kValid) + "roles {";
  for (int i = 0; i <= kMaxRoleDevices; ++i) many += " head: " + std::to_string(i);
  EXPECT_NE(errorOf(many + " }\n").find("roles.head: 17 devices, at most 16"), std::string::npos);
  EXPECT_EQ(errorOf(std::string(kValid) + "head_frame { axes: \"x,y,y\" }\n"),
            "w.textproto:12:1: head_frame.axes: wall axis y is named twice in \"x,y,y\"");
}

// The web handheld's section: defaults, and each refusal naming the file, line and field.
TEST(WallFile, WebSectionGetsItsDefaults) {
  auto none = parseWallFile(kValid, "w.textproto");
  ASSERT_TRUE(none.ok()) << none.error().message();
  EXPECT_FALSE(none->has_web());
  auto web =
      parseWallFile(std::string(kValid) + "web { listen: \"0.0.0.0:8080\" }\n", "w.textproto");
  ASSERT_TRUE(web.ok()) << web.error().message();
  EXPECT_EQ(web->web().first_device(), kDefaultWebFirstDevice);
  EXPECT_EQ(web->web().max_phones(), kDefaultWebMaxPhones);
  auto set = parseWallFile(std::string(kValid) +
                               "web { first_device: 200 max_phones: 64 public_url: "
                               "\"https://wall.lab:8443/steer\" }\n",
                           "w.textproto");
  ASSERT_TRUE(set.ok()) << set.error().message();
  EXPECT_EQ(set->web().first_device(), 200u);
  EXPECT_EQ(set->web().max_phones(), 64u);
}

TEST(WallFile, WebSectionRefusalsNameTheirLineAndField) {
  const std::string base(kValid);
  EXPECT_EQ(errorOf(base + "web {\n  max_phones: 65\n}\n"),
            "w.textproto:13:3: web.max_phones: 65 is outside 1..64");
  EXPECT_EQ(errorOf(base + "web {\n  listen: \"nowhere\"\n}\n").substr(0, 30),
            "w.textproto:13:3: web.listen: ");
  EXPECT_EQ(errorOf(base + "web {\n  public_url: \"ftp://wall\"\n}\n"),
            "w.textproto:13:3: web.public_url: 'ftp://wall' is not an http:// or https:// URL "
            "without a query or fragment (the page's token goes in the fragment)");
  EXPECT_NE(errorOf(base + "web { public_url: \"http://wall/#x\" }\n").find("web.public_url"),
            std::string::npos);
  EXPECT_NE(errorOf(base + "web { public_url: \"http:// wall\" }\n").find("web.public_url"),
            std::string::npos);
  EXPECT_EQ(errorOf(base + "web {\n  first_device: 4294967290\n}\n"),
            "w.textproto:13:3: web.first_device: 4294967290 + 8 phones runs past the last "
            "device id");
  EXPECT_EQ(errorOf(base + "usb_pointers { vendor_id: 0x46d product_id: 0xc077 device_id: 103 "
                           "kind: RELATIVE_MOUSE }\nweb {\n  first_device: 100\n}\n"),
            "w.textproto:14:3: web.first_device: the web devices 100..107 include device 103 of "
            "usb_pointers[0] (at w.textproto:12:52): give the phones other ids");
  EXPECT_NE(errorOf(base + "web {\n  listen: \"127.0.0.1:7000\"\n}\n")
                .find("w.textproto:13:3: web.listen: 127.0.0.1:7000 is also the address of "
                      "compositors[0].listen"),
            std::string::npos);
}

}  // namespace
}  // namespace metawall::wall
