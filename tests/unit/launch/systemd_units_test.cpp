// A node's systemd units from a wall file (tools/launch systemd_units.h): which instances run on
// which host, what the environment files say, and the udev rule of the USB pointers.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include <fmt/format.h>

#include "metawall/auth/stream_key.h"
#include "metawall/launch/systemd_units.h"
#include "metawall/wall/wall_file.h"
#include "temp_dir.h"

namespace metawall::launch {
namespace {

// Two render nodes, one display node that also runs stated, one USB pointer (twice listed).
v1::WallFile clusterWall() {
  auto w =
      wall::loadWallFile(std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/demo-3x3.textproto");
  EXPECT_TRUE(w.ok()) << w.error().message();
  for (auto& r : *w->mutable_renderers()) r.set_host(r.id() < 3 ? "render-a" : "render-b");
  for (auto& c : *w->mutable_compositors()) {
    c.set_listen(c.id() == 2 ? "render-b:7712" : "display:" + std::to_string(7710 + c.id()));
  }
  w->mutable_stated()->set_udp("display:7700");
  w->mutable_stated()->set_query("tcp:display:7701");
  for (int i = 0; i < 2; ++i) {
    auto* p = w->add_usb_pointers();
    p->set_vendor_id(0x046d);
    p->set_product_id(0xc077);
    p->set_device_id(100 + i);
  }
  return *w;
}

std::map<std::string, std::string> byPath(const NodeUnits& u) {
  std::map<std::string, std::string> m;
  for (const auto& f : u.files) m[f.path.string()] = f.content;
  return m;
}

TEST(SystemdUnitsTest, RenderNodeGetsItsRendererInstancesAndEnvironmentFiles) {
  UnitOptions o;
  o.node = "render-a";
  o.bin_dir = "/opt/metawall/bin";
  auto u = nodeUnits(clusterWall(), "name: \"x\"", o);
  ASSERT_TRUE(u.ok()) << u.error().message();
  EXPECT_FALSE(u->stated);
  EXPECT_EQ(u->renderers, (std::vector<uint32_t>{0, 1, 2}));
  EXPECT_TRUE(u->compositors.empty());
  EXPECT_EQ(u->instances,
            (std::vector<std::string>{"metawall-renderd@0.service", "metawall-renderd@1.service",
                                      "metawall-renderd@2.service"}));
  const auto files = byPath(*u);
  ASSERT_TRUE(files.contains("systemd/metawall-renderd@.service"));
  EXPECT_FALSE(files.contains("systemd/metawall-compositord@.service"));
  EXPECT_FALSE(files.contains("udev/70-metawall-usb-pointers.rules"));
  EXPECT_FALSE(files.contains("udev/71-metawall-usb-group.rules"));
  const std::string& unit = files.at("systemd/metawall-renderd@.service");
  EXPECT_NE(
      unit.find("ExecStart=/opt/metawall/bin/metawall-renderd --wall ${METAWALL_WALL} --id %i"),
      std::string::npos)
      << unit;
  EXPECT_NE(unit.find("EnvironmentFile=/etc/metawall/renderd-%i.env"), std::string::npos);
  for (const char* key : {"Type=notify", "WatchdogSec=", "Restart=on-failure", "DynamicUser=yes",
                          "ProtectSystem=strict", "NoNewPrivileges=yes", "PrivateTmp=yes",
                          "RestrictAddressFamilies=", "ProtectHome=yes"}) {
    EXPECT_NE(unit.find(key), std::string::npos) << key;
  }
  EXPECT_EQ(unit.find('@' + std::string("BIN_DIR@")), std::string::npos);
  const std::string& env = files.at("metawall/renderd-1.env");
  EXPECT_NE(env.find("METAWALL_WALL=\"/etc/metawall/wall.textproto\""), std::string::npos) << env;
  EXPECT_NE(env.find("METAWALL_DATASET=\"/srv/metawall/dataset\""), std::string::npos);
  EXPECT_NE(env.find("METAWALL_MODE=\"foveated\""), std::string::npos);
  EXPECT_EQ(files.at("metawall/wall.textproto"), "name: \"x\"");
  EXPECT_NE(files.at("systemd/metawall.target")
                .find("Wants=metawall-renderd@0.service metawall-renderd@1.service "
                      "metawall-renderd@2.service"),
            std::string::npos);
}

TEST(SystemdUnitsTest, NodeWithRenderersAndACompositorGetsBoth) {
  UnitOptions o;
  o.node = "render-b";
  o.mode = wall::ViewMode::kFullres;
  o.compositor_out = "png:/var/lib/metawall/out";
  auto u = nodeUnits(clusterWall(), "", o);
  ASSERT_TRUE(u.ok()) << u.error().message();
  EXPECT_EQ(u->renderers, (std::vector<uint32_t>{3, 4, 5}));
  EXPECT_EQ(u->compositors, (std::vector<uint32_t>{2}));
  const auto files = byPath(*u);
  const std::string& env = files.at("metawall/compositord-2.env");
  EXPECT_NE(env.find("METAWALL_OUT=\"png:/var/lib/metawall/out\""), std::string::npos) << env;
  EXPECT_NE(env.find("METAWALL_MODE=\"fullres\""), std::string::npos);
  EXPECT_NE(
      files.at("systemd/metawall-compositord@.service").find("--id %i --mode ${METAWALL_MODE}"),
      std::string::npos);
}

TEST(SystemdUnitsTest, StatedNodeGetsTheUdevRuleForItsPointers) {
  UnitOptions o;
  o.node = "display";
  o.usb_group = "wallusb";
  auto u = nodeUnits(clusterWall(), "", o);
  ASSERT_TRUE(u.ok()) << u.error().message();
  EXPECT_TRUE(u->stated);
  EXPECT_EQ(u->compositors, (std::vector<uint32_t>{0, 1}));
  EXPECT_EQ(u->instances.front(), "metawall-stated.service");
  const auto files = byPath(*u);
  const std::string& rule = files.at("udev/70-metawall-usb-pointers.rules");
  // One line per distinct VID:PID, which only marks the device: no group, no mode.
  EXPECT_EQ(std::count(rule.begin(), rule.end(), '\n') - std::count(rule.begin(), rule.end(), '#'),
            1)
      << rule;
  EXPECT_NE(rule.find("SUBSYSTEM==\"usb\", ENV{DEVTYPE}==\"usb_device\", ATTR{idVendor}==\"046d\", "
                      "ATTR{idProduct}==\"c077\", ENV{METAWALL_USB_POINTER}=\"1\"\n"),
            std::string::npos)
      << rule;
  EXPECT_EQ(rule.find("GROUP="), std::string::npos) << rule;
  // The rule that gives marked devices to the group comes with it, after it (udev orders the
  // rules by file name), naming --usb-group: in /etc it takes the packaged one's place.
  const std::string& group = files.at("udev/71-metawall-usb-group.rules");
  EXPECT_NE(group.find("\nSUBSYSTEM==\"usb\", ENV{DEVTYPE}==\"usb_device\", "
                       "ENV{METAWALL_USB_POINTER}==\"1\", GROUP=\"wallusb\", MODE=\"0660\"\n"),
            std::string::npos)
      << group;
  EXPECT_LT(std::string(kUdevMarkRuleFile), std::string(kUdevGroupRuleFile));
  EXPECT_NE(files.at("systemd/metawall-stated.service").find("SupplementaryGroups=wallusb"),
            std::string::npos);
  EXPECT_NE(files.at("sysusers.d/metawall.conf").find("g wallusb -"), std::string::npos);
  EXPECT_EQ(files.count("systemd/metawall-stated.service.d/keys.conf"), 0u);  // no keys_file
}

TEST(SystemdUnitsTest, SignedWallPassesTheKeysToStatedAsACredential) {
  UnitOptions o;
  o.node = "display";
  o.bin_dir = "/opt/mw/bin";
  o.config_dir = "/etc/wall";
  v1::WallFile wall = clusterWall();
  wall.set_keys_file("keys.txt");
  auto u = nodeUnits(wall, "", o);
  ASSERT_TRUE(u.ok()) << u.error().message();
  const std::string dropin = byPath(*u).at("systemd/metawall-stated.service.d/keys.conf");
  EXPECT_NE(dropin.find("LoadCredential=keys:/etc/wall/keys.txt\n"), std::string::npos) << dropin;
  // The drop-in only sets the variable the main unit's command line takes: it does not repeat it.
  EXPECT_NE(dropin.find("\nEnvironment=\"METAWALL_KEYS_ARGS=--keys %d/keys\"\n"), std::string::npos)
      << dropin;
  EXPECT_EQ(dropin.find("ExecStart="), std::string::npos) << dropin;
  EXPECT_NE(byPath(*u)
                .at("systemd/metawall-stated.service")
                .find("\nExecStart=/opt/mw/bin/metawall-stated --wall ${METAWALL_WALL} "
                      "$METAWALL_KEYS_ARGS $METAWALL_ARGS\n"),
            std::string::npos);
  wall.set_keys_file("/srv/secret/keys.txt");
  u = nodeUnits(wall, "", o);
  ASSERT_TRUE(u.ok());
  EXPECT_NE(byPath(*u)
                .at("systemd/metawall-stated.service.d/keys.conf")
                .find("LoadCredential=keys:/srv/secret/keys.txt\n"),
            std::string::npos);
  o.node = "render-a";  // no stated there: no drop-in
  u = nodeUnits(wall, "", o);
  ASSERT_TRUE(u.ok());
  EXPECT_EQ(byPath(*u).count("systemd/metawall-stated.service.d/keys.conf"), 0u);
}

// renderd@ may open the GPU the node has, and no other device.
TEST(SystemdUnitsTest, RenderdUnitOpensTheDevicesOfTheNodesGpu) {
  UnitOptions o;
  o.node = "render-a";
  auto unitFor = [&](const std::string& gpu, int gpus) {
    o.gpu = gpu;
    o.nvidia_gpus = gpus;
    auto u = nodeUnits(clusterWall(), "", o);
    EXPECT_TRUE(u.ok()) << u.error().message();
    return u.ok() ? byPath(*u).at("systemd/metawall-renderd@.service") : std::string();
  };
  const std::string mesa = unitFor("mesa", 1);
  EXPECT_NE(mesa.find("\nDevicePolicy=closed\nSupplementaryGroups=render video\n"
                      "DeviceAllow=char-drm rw\n"),
            std::string::npos)
      << mesa;
  EXPECT_EQ(mesa.find("DeviceAllow=/dev/nvidia"), std::string::npos) << mesa;
  const std::string nvidia = unitFor("nvidia", 2);
  EXPECT_NE(nvidia.find("DeviceAllow=char-drm rw\nDeviceAllow=/dev/nvidiactl rw\n"
                        "DeviceAllow=/dev/nvidia0 rw\nDeviceAllow=/dev/nvidia1 rw\n"
                        "DeviceAllow=/dev/nvidia-uvm rw\nDeviceAllow=/dev/nvidia-modeset rw\n"),
            std::string::npos)
      << nvidia;
  EXPECT_EQ(nvidia.find("/dev/nvidia2"), std::string::npos);
  const std::string none = unitFor("none", 1);
  EXPECT_NE(none.find("DevicePolicy=closed\n"), std::string::npos) << none;
  EXPECT_EQ(none.find("DeviceAllow="), std::string::npos) << none;
  EXPECT_EQ(none.find("SupplementaryGroups="), std::string::npos) << none;
  for (const std::string& unit : {mesa, nvidia, none})
    EXPECT_EQ(unit.find('@' + std::string("GPU_DEVICES@")), std::string::npos) << unit;

  o.gpu = "amd";
  auto bad = nodeUnits(clusterWall(), "", o);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().message(), "--gpu amd: must be mesa, nvidia or none");
  o.gpu = "nvidia";
  o.nvidia_gpus = 0;
  bad = nodeUnits(clusterWall(), "", o);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().message(), "--nvidia-gpus 0: must be 1 to 64");
}

TEST(SystemdUnitsTest, DetectsTheGpuFromTheDeviceNodes) {
  const auto dev = std::filesystem::path(::testing::TempDir()) / "units_gpu_dev";
  std::filesystem::remove_all(dev);
  std::filesystem::create_directories(dev / "dri");
  std::ofstream(dev / "dri" / "renderD128").put('x');
  int gpus = 0;
  EXPECT_EQ(detectGpu(dev, gpus), "mesa");
  for (const char* name : {"nvidiactl", "nvidia0", "nvidia1", "nvidia-uvm", "nvidia-modeset"})
    std::ofstream(dev / name).put('x');
  EXPECT_EQ(detectGpu(dev, gpus), "nvidia");
  EXPECT_EQ(gpus, 2);
  EXPECT_EQ(detectGpu(dev / "missing", gpus), "mesa");
  std::filesystem::remove_all(dev);
  EXPECT_TRUE(isLocalNode("127.0.0.1"));
  EXPECT_TRUE(isLocalNode("localhost"));
  EXPECT_FALSE(isLocalNode("192.0.2.77"));  // TEST-NET-1: no machine has it
}

// Two compositors of one node never share a state directory (png output, say); every unit points
// at the installed README.
TEST(SystemdUnitsTest, EachCompositorHasItsOwnStateDirectoryAndUnitsTheirDocumentation) {
  UnitOptions o;
  o.node = "display";
  o.doc_dir = "/usr/share/doc/metawall";
  auto u = nodeUnits(clusterWall(), "", o);
  ASSERT_TRUE(u.ok()) << u.error().message();
  const auto files = byPath(*u);
  const std::string& compositord = files.at("systemd/metawall-compositord@.service");
  EXPECT_NE(compositord.find("\nStateDirectory=metawall/compositord-%i\n"), std::string::npos)
      << compositord;
  EXPECT_EQ(compositord.find("StateDirectory=metawall\n"), std::string::npos);
  o.node = "render-a";
  auto r = nodeUnits(clusterWall(), "", o);
  ASSERT_TRUE(r.ok()) << r.error().message();
  for (const auto& [path, content] :
       {std::pair{"stated", files.at("systemd/metawall-stated.service")},
        std::pair{"compositord", compositord},
        std::pair{"renderd", byPath(*r).at("systemd/metawall-renderd@.service")}}) {
    EXPECT_NE(content.find(fmt::format("\nDocumentation=man:metawall-{}(8) "
                                       "file:/usr/share/doc/metawall/systemd.md\n",
                                       path)),
              std::string::npos)
        << path << ":\n"
        << content;
    EXPECT_EQ(content.find("https://"), std::string::npos) << path;
  }
}

// Every daemon unit of every node loads the one key of the wall from config_dir, and says so where
// an operator reads it; metawall.target and the environment files carry no key.
TEST(SystemdUnitsTest, EveryDaemonUnitLoadsTheWallsStreamKeyAsACredential) {
  UnitOptions o;
  o.config_dir = "/etc/wall";
  size_t units = 0;
  for (const char* node : {"display", "render-a", "render-b"}) {
    SCOPED_TRACE(node);
    o.node = node;
    auto u = nodeUnits(clusterWall(), "", o);
    ASSERT_TRUE(u.ok()) << u.error().message();
    for (const auto& [path, content] : byPath(*u)) {
      SCOPED_TRACE(path);
      const bool daemon_unit = path.starts_with("systemd/") && path.ends_with(".service");
      const size_t at = content.find("LoadCredential=stream-key:");
      if (!daemon_unit) {
        EXPECT_EQ(at, std::string::npos);
        continue;
      }
      ++units;
      // In [Service], once, naming config_dir's key.
      EXPECT_NE(content.find("[Service]\nLoadCredential=stream-key:/etc/wall/stream.key\n"),
                std::string::npos)
          << content;
      EXPECT_EQ(content.find("LoadCredential=stream-key:", at + 1), std::string::npos);
      // Room for the wall's streams and a flood the daemon refuses, once, in [Service].
      const size_t service = content.find("\n[Service]\n");
      const size_t limit = content.find("\nLimitNOFILE=65536\n");
      EXPECT_NE(limit, std::string::npos) << content;
      EXPECT_GT(limit, service) << content;
      EXPECT_EQ(content.find("LimitNOFILE=", limit + 2), std::string::npos);
      // A set-up error (exit 3) or a bad command line (2) is not restarted in a loop.
      EXPECT_NE(content.find("\nRestart=on-failure\n"), std::string::npos) << content;
      EXPECT_NE(content.find("\nRestartPreventExitStatus=2 3\n"), std::string::npos) << content;
      // The header: the same key on every node, at that path.
      EXPECT_EQ(content.find("# "), 0u);
      const std::string head = content.substr(0, content.find("\n[Unit]"));
      EXPECT_NE(head.find("hands the daemon /etc/wall/stream.key as its credential"),
                std::string::npos)
          << head;
      EXPECT_NE(head.find("The key must be copied to every node of the\n# wall, at that same path"),
                std::string::npos)
          << head;
      EXPECT_NE(head.find("To rotate it"), std::string::npos) << head;
    }
  }
  // stated and compositord@ on display, renderd@ on render-a, renderd@ and compositord@ on
  // render-b.
  EXPECT_EQ(units, 5u);
}

TEST(SystemdUnitsTest, StreamKeyIsMadeOnceAndNeverReplaced) {
  testing::TempDir dir;
  const std::filesystem::path key = dir.path() / "metawall" / kStreamKeyFile;
  auto made = ensureStreamKey(key);
  ASSERT_TRUE(made.ok()) << made.error().message();
  EXPECT_TRUE(*made);
  struct stat st {};
  ASSERT_EQ(::stat(key.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0600u);
  ASSERT_TRUE(auth::loadStreamKey(key).ok());
  auto text = [&] {
    std::ifstream in(key);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  };
  const std::string first = text();
  // Again: kept, byte for byte (the wall's other nodes hold a copy of it).
  made = ensureStreamKey(key);
  ASSERT_TRUE(made.ok()) << made.error().message();
  EXPECT_FALSE(*made);
  EXPECT_EQ(text(), first);
  // A key the daemons would refuse is an error, and is left as it is.
  ::chmod(key.c_str(), 0644);
  made = ensureStreamKey(key);
  ASSERT_FALSE(made.ok());
  EXPECT_NE(made.error().message().find("chmod 600"), std::string::npos) << made.error().message();
  EXPECT_EQ(text(), first);
}

TEST(SystemdUnitsTest, NodeThatRunsNothingIsAnErrorNamingTheHosts) {
  UnitOptions o;
  o.node = "elsewhere";
  auto u = nodeUnits(clusterWall(), "", o);
  ASSERT_FALSE(u.ok());
  EXPECT_NE(u.error().message().find("node elsewhere runs no daemon"), std::string::npos);
  EXPECT_NE(u.error().message().find("display, render-a, render-b"), std::string::npos)
      << u.error().message();
}

TEST(SystemdUnitsTest, WallWithoutPointersHasNoUdevRule) {
  auto w = clusterWall();
  w.clear_usb_pointers();
  EXPECT_EQ(udevRule(w, "g"), "");
  UnitOptions o;
  o.node = "display";
  auto u = nodeUnits(w, "", o);
  ASSERT_TRUE(u.ok()) << u.error().message();
  for (const auto& f : u->files) EXPECT_FALSE(f.path.string().starts_with("udev/")) << f.path;
}

// The package's defaults come from the same templates and substitutions as a node's units: for
// the prefix, with no wall, and metawall.target without instances.
TEST(SystemdUnitsTest, PackagedUnitsAreTheTemplatesForThePrefixWithoutAWall) {
  const auto files = packagedUnits("/usr");
  std::map<std::string, std::string> by_path;
  for (const auto& f : files) by_path[f.path.string()] = f.content;
  EXPECT_EQ(by_path.size(), 8u);
  for (const char* path :
       {"lib/systemd/system/metawall-stated.service", "lib/systemd/system/metawall-webd.service",
        "lib/systemd/system/metawall-renderd@.service",
        "lib/systemd/system/metawall-compositord@.service",
        "lib/systemd/system/metawall-bridge@.service", "lib/systemd/system/metawall.target",
        "lib/udev/rules.d/71-metawall-usb-group.rules", "lib/sysusers.d/metawall.conf"}) {
    ASSERT_TRUE(by_path.contains(path)) << path;
    const std::string& content = by_path.at(path);
    // Filled in: no placeholder is left, and nothing names a node or a wall.
    EXPECT_EQ(content.find('@' + std::string("BIN_DIR@")), std::string::npos) << path;
    EXPECT_EQ(content.find("_DIR@"), std::string::npos) << path;
    EXPECT_EQ(content.find("@NODE@"), std::string::npos) << path;
    EXPECT_EQ(content.find("@INSTANCES"), std::string::npos) << path;
    EXPECT_EQ(content.find("@GPU_DEVICES@"), std::string::npos) << path;
    EXPECT_EQ(content.find("@USB_GROUP@"), std::string::npos) << path;
    EXPECT_EQ(content.find("of wall"), std::string::npos) << path;
  }
  // The daemon units are what nodeUnits writes for a node with the same paths, but for their
  // header: the same templates, the same substitutions.
  UnitOptions o;
  o.node = "display";
  o.bin_dir = "/usr/bin";
  o.doc_dir = "/usr/share/doc/metawall";
  o.gpu = "mesa";
  auto display = nodeUnits(clusterWall(), "", o);
  ASSERT_TRUE(display.ok()) << display.error().message();
  o.node = "render-a";
  auto render = nodeUnits(clusterWall(), "", o);
  ASSERT_TRUE(render.ok()) << render.error().message();
  auto body = [](const std::string& unit) { return unit.substr(unit.find("\n[Unit]\n")); };
  EXPECT_EQ(body(by_path.at("lib/systemd/system/metawall-stated.service")),
            body(byPath(*display).at("systemd/metawall-stated.service")));
  EXPECT_EQ(body(by_path.at("lib/systemd/system/metawall-compositord@.service")),
            body(byPath(*display).at("systemd/metawall-compositord@.service")));
  EXPECT_EQ(body(by_path.at("lib/systemd/system/metawall-renderd@.service")),
            body(byPath(*render).at("systemd/metawall-renderd@.service")));
  for (const char* unit : {"metawall-stated.service", "metawall-renderd@.service",
                           "metawall-compositord@.service", "metawall-webd.service"}) {
    const std::string& content = by_path.at(std::string("lib/systemd/system/") + unit);
    EXPECT_NE(content.find("[Service]\nLoadCredential=stream-key:/etc/metawall/stream.key\n"),
              std::string::npos)
        << content;
    EXPECT_NE(content.find("\nExecStart=/usr/bin/metawall-"), std::string::npos) << content;
    EXPECT_NE(content.find("\nWantedBy=metawall.target\n"), std::string::npos) << content;
    EXPECT_NE(content.find("the packaged default"), std::string::npos) << content;
  }
  EXPECT_NE(by_path.at("lib/systemd/system/metawall-renderd@.service")
                .find("\nSupplementaryGroups=render video\nDeviceAllow=char-drm rw\n"),
            std::string::npos);
  const std::string& target = by_path.at("lib/systemd/system/metawall.target");
  EXPECT_EQ(target.find("Wants="), std::string::npos) << target;
  EXPECT_NE(target.find("\nDescription=metawall daemons of this node\n"), std::string::npos)
      << target;
  EXPECT_NE(target.find("\nWantedBy=multi-user.target\n"), std::string::npos) << target;
  EXPECT_NE(target.find("\nDocumentation=man:metawall-launch(1) "
                        "file:/usr/share/doc/metawall/systemd.md\n"),
            std::string::npos)
      << target;
  EXPECT_EQ(by_path.at("lib/udev/rules.d/71-metawall-usb-group.rules"),
            usbGroupRule("metawall-usb"));
  EXPECT_NE(by_path.at("lib/sysusers.d/metawall.conf").find("\ng metawall-usb -\n"),
            std::string::npos);
  // Another prefix: its programs and its notes.
  const auto local = packagedUnits("/opt/mw");
  const auto stated = std::find_if(local.begin(), local.end(), [](const GeneratedFile& f) {
    return f.path == "lib/systemd/system/metawall-stated.service";
  });
  ASSERT_NE(stated, local.end());
  EXPECT_NE(stated->content.find("\nExecStart=/opt/mw/bin/metawall-stated "), std::string::npos);
  EXPECT_NE(stated->content.find(" file:/opt/mw/share/doc/metawall/systemd.md\n"),
            std::string::npos);
}

// The web handheld: webd on the master compositor's node by default, the master's thumbnail in a
// runtime directory webd (another dynamic user) can read, and the stream key like every daemon.
TEST(SystemdUnitsTest, WebHandheldRunsBesideTheMasterCompositorAndServesItsThumbnail) {
  v1::WallFile wall = clusterWall();
  wall.mutable_web()->set_listen("0.0.0.0:8080");
  EXPECT_EQ(webHost(wall), "display");
  UnitOptions o;
  o.node = "display";
  o.config_dir = "/etc/wall";
  auto u = nodeUnits(wall, "", o);
  ASSERT_TRUE(u.ok()) << u.error().message();
  EXPECT_TRUE(u->webd);
  EXPECT_NE(std::find(u->instances.begin(), u->instances.end(), "metawall-webd.service"),
            u->instances.end());
  const auto files = byPath(*u);
  const std::string& unit = files.at("systemd/metawall-webd.service");
  for (const char* line : {"[Service]\nLoadCredential=stream-key:/etc/wall/stream.key\n",
                           "\nType=notify\n", "\nEnvironmentFile=/etc/wall/webd.env\n",
                           "--wall ${METAWALL_WALL} --stream-key "
                           "%d/stream-key $METAWALL_KEYS_ARGS $METAWALL_ARGS\n",
                           "\nDynamicUser=yes\n", "\nRestart=on-failure\n"}) {
    EXPECT_NE(unit.find(line), std::string::npos) << line << "\n" << unit;
  }
  EXPECT_EQ(unit.find('@' + std::string("BIN_DIR@")), std::string::npos);
  const std::string& env = files.at("metawall/webd.env");
  EXPECT_NE(env.find("METAWALL_WALL=\"/etc/wall/wall.textproto\""), std::string::npos) << env;
  EXPECT_NE(env.find("METAWALL_ARGS=\"--thumbnail /run/metawall-thumbnail/thumbnail.png\""),
            std::string::npos)
      << env;
  EXPECT_NE(files.at("metawall/compositord-0.env")
                .find("METAWALL_ARGS=\"--out thumb:/run/metawall-thumbnail/thumbnail.png\""),
            std::string::npos)
      << files.at("metawall/compositord-0.env");
  EXPECT_NE(files.at("metawall/compositord-1.env").find("METAWALL_ARGS=\"\""), std::string::npos);
  const std::string& dropin = files.at("systemd/metawall-compositord@0.service.d/thumbnail.conf");
  EXPECT_NE(
      dropin.find("[Service]\nRuntimeDirectory=metawall-thumbnail\nRuntimeDirectoryMode=0755\n"),
      std::string::npos)
      << dropin;
  EXPECT_NE(dropin.find("\nUMask=0022\n"), std::string::npos) << dropin;
  EXPECT_NE(files.at("systemd/metawall.target").find("metawall-webd.service"), std::string::npos);
  // Other nodes run no webd.
  o.node = "render-a";
  auto r = nodeUnits(wall, "", o);
  ASSERT_TRUE(r.ok()) << r.error().message();
  EXPECT_FALSE(r->webd);
  EXPECT_FALSE(byPath(*r).contains("systemd/metawall-webd.service"));
}

// A signed wall: webd signs each phone's packets with its device's key, handed over as stated's
// is, and only on webd's node.
TEST(SystemdUnitsTest, SignedWallPassesTheKeysToWebdAsACredential) {
  v1::WallFile wall = clusterWall();
  wall.set_keys_file("keys.txt");
  wall.mutable_web()->set_host("kiosk");
  UnitOptions o;
  o.node = "kiosk";
  o.config_dir = "/etc/wall";
  auto u = nodeUnits(wall, "", o);
  ASSERT_TRUE(u.ok()) << u.error().message();
  const std::string dropin = byPath(*u).at("systemd/metawall-webd.service.d/keys.conf");
  EXPECT_NE(dropin.find("LoadCredential=keys:/etc/wall/keys.txt\n"), std::string::npos) << dropin;
  EXPECT_NE(dropin.find("\nEnvironment=\"METAWALL_KEYS_ARGS=--keys %d/keys\"\n"), std::string::npos)
      << dropin;
  EXPECT_FALSE(byPath(*u).contains("systemd/metawall-stated.service.d/keys.conf"));
  o.node = "display";  // stated's node, no webd there
  u = nodeUnits(wall, "", o);
  ASSERT_TRUE(u.ok());
  EXPECT_FALSE(byPath(*u).contains("systemd/metawall-webd.service.d/keys.conf"));
  EXPECT_TRUE(byPath(*u).contains("systemd/metawall-stated.service.d/keys.conf"));
}

TEST(SystemdUnitsTest, WebHostNamesWebdsNodeWhichMayRunNothingElse) {
  v1::WallFile wall = clusterWall();
  wall.mutable_web()->set_host("kiosk");
  UnitOptions o;
  o.node = "kiosk";
  auto u = nodeUnits(wall, "", o);
  ASSERT_TRUE(u.ok()) << u.error().message();
  EXPECT_EQ(u->instances, (std::vector<std::string>{"metawall-webd.service"}));
  // The master's thumbnail is on another node: webd serves none, the master writes none.
  EXPECT_NE(byPath(*u).at("metawall/webd.env").find("METAWALL_ARGS=\"\""), std::string::npos);
  o.node = "display";
  auto d = nodeUnits(wall, "", o);
  ASSERT_TRUE(d.ok()) << d.error().message();
  EXPECT_FALSE(d->webd);
  const auto files = byPath(*d);
  EXPECT_FALSE(files.contains("systemd/metawall-compositord@0.service.d/thumbnail.conf"));
  EXPECT_EQ(files.at("metawall/compositord-0.env").find("thumb:"), std::string::npos);
  // A node the wall names nowhere lists webd's host among the wall's.
  o.node = "elsewhere";
  auto e = nodeUnits(wall, "", o);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message().find("kiosk"), std::string::npos) << e.error().message();
}

TEST(SystemdUnitsTest, WallWithoutAWebSectionHasNoWebd) {
  EXPECT_EQ(webHost(clusterWall()), "");
  UnitOptions o;
  o.node = "display";
  auto u = nodeUnits(clusterWall(), "", o);
  ASSERT_TRUE(u.ok()) << u.error().message();
  EXPECT_FALSE(u->webd);
  const auto files = byPath(*u);
  EXPECT_FALSE(files.contains("systemd/metawall-webd.service"));
  EXPECT_FALSE(files.contains("metawall/webd.env"));
  EXPECT_EQ(files.at("metawall/compositord-0.env").find("thumb:"), std::string::npos);
}

}  // namespace
}  // namespace metawall::launch
