#include "metawall/launch/systemd_units.h"
#include "metawall/core/file_io.h"

#include <ifaddrs.h>
#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <set>
#include <system_error>

#include <fmt/format.h>

#include "metawall/auth/stream_key.h"
#include "metawall/wall/frame_view.h"
#include "metawall/wall/wall_file.h"
#include "unit_templates.h"

namespace metawall::launch {
namespace {

std::string replaceAll(std::string text, std::string_view from, std::string_view to) {
  for (size_t pos = text.find(from); pos != std::string::npos;
       pos = text.find(from, pos + to.size())) {
    text.replace(pos, from.size(), to);
  }
  return text;
}

// The host of "HOST:PORT", "tcp:HOST:PORT" or "[v6]:PORT"; empty for unix: or bad text.
std::string hostOf(std::string_view address) {
  if (address.starts_with("unix:")) return {};
  if (address.starts_with("tcp:")) address.remove_prefix(4);
  auto hp = core::parseHostPort(address);
  return hp ? hp->host : std::string();
}

// An environment file line: systemd's EnvironmentFile= takes KEY=VALUE, quotes allowed.
std::string envLine(std::string_view key, std::string_view value) {
  std::string quoted;
  for (char c : value) {
    if (c == '"' || c == '\\') quoted += '\\';
    quoted += c;
  }
  return fmt::format("{}=\"{}\"\n", key, quoted);
}

// renderd's device lines for `gpu` (UnitOptions::gpu, already checked). char-drm is the DRM
// class: every /dev/dri/renderD* (what EGL opens) and card*. NVIDIA's EGL driver also opens its
// own character devices, which systemd names by path.
std::string gpuDeviceLines(const UnitOptions& o) {
  if (o.gpu == "none") return "# none: Mesa's llvmpipe draws on the CPU\n";
  std::string lines = "SupplementaryGroups=render video\nDeviceAllow=char-drm rw\n";
  if (o.gpu == "nvidia") {
    lines += "DeviceAllow=/dev/nvidiactl rw\n";
    for (int i = 0; i < o.nvidia_gpus; ++i)
      lines += fmt::format("DeviceAllow=/dev/nvidia{} rw\n", i);
    lines += "DeviceAllow=/dev/nvidia-uvm rw\nDeviceAllow=/dev/nvidia-modeset rw\n";
  }
  return lines;
}

// A template with the installation's paths, the GPU's device lines and the USB group filled in.
std::string fillTemplate(std::string text, const UnitOptions& o) {
  text = replaceAll(std::move(text), "@BIN_DIR@", o.bin_dir.string());
  text = replaceAll(std::move(text), "@CONFIG_DIR@", o.config_dir.string());
  text = replaceAll(std::move(text), "@DOC_DIR@", o.doc_dir.string());
  text = replaceAll(std::move(text), "@GPU_DEVICES@\n", gpuDeviceLines(o));
  return replaceAll(std::move(text), "@USB_GROUP@", o.usb_group);
}

// A daemon unit from its template: filled in, with the LoadCredential= of the wall's stream key
// first in [Service], and after `header` the comment that says where the key comes from, where an
// operator reads the unit. The node's units and the packaged defaults both come through here, so
// that they differ only in their header and paths.
std::string daemonUnit(const std::string& header, std::string text, const UnitOptions& o) {
  const std::string key_path = (o.config_dir / kStreamKeyFile).string();
  text = fillTemplate(std::move(text), o);
  const std::string service = "[Service]\n";
  // Every template has one (deploy/systemd); the unit tests check that each unit loads the key.
  const size_t at = text.find(service);
  if (at != std::string::npos) {
    text.insert(at + service.size(),
                fmt::format("LoadCredential={}:{}\n", auth::kStreamKeyCredential, key_path));
  }
  return header +
         fmt::format(
             "# Stream key: LoadCredential= below hands the daemon {0} as its credential\n"
             "# '{1}' ($CREDENTIALS_DIRECTORY/{1}). The key must be copied to every node of the\n"
             "# wall, at that same path, mode 0600, owned by root: the daemons prove it to each\n"
             "# other on every stream and refuse one with another key. To rotate it: delete it,\n"
             "# run metawall-launch units again, copy the new key to every node, then restart\n"
             "# metawall.target on all nodes together.\n",
             key_path, auth::kStreamKeyCredential) +
         text;
}

// The sysusers.d entry of the USB pointers' group.
std::string sysusersEntry(const std::string& group) {
  return fmt::format(
      "# The group of metawall's USB pointers (udev rule, metawall-stated's SupplementaryGroups=)\n"
      "g {} -\n",
      group);
}

}  // namespace

std::string webHost(const v1::WallFile& wall) {
  if (!wall.has_web()) return {};
  if (!wall.web().host().empty()) return wall.web().host();
  for (const auto& c : wall.compositors()) {
    if (c.id() == 0) return hostOf(c.listen());
  }
  return {};
}

std::string detectGpu(const std::filesystem::path& dev, int& nvidia_gpus) {
  nvidia_gpus = 0;
  std::error_code ec;
  for (std::filesystem::directory_iterator it(dev, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() > 6 && name.starts_with("nvidia") &&
        std::all_of(name.begin() + 6, name.end(), [](char c) { return c >= '0' && c <= '9'; })) {
      ++nvidia_gpus;
    }
  }
  if (std::filesystem::exists(dev / "nvidiactl", ec)) {
    nvidia_gpus = std::max(nvidia_gpus, 1);
    return "nvidia";
  }
  nvidia_gpus = 1;
  return "mesa";
}

bool isLocalNode(const std::string& node) {
  if (node == "localhost" || node.starts_with("127.") || node == "::1") return true;
  char host[256] = {};
  if (gethostname(host, sizeof(host) - 1) == 0 && node == host) return true;
  ifaddrs* addrs = nullptr;
  if (getifaddrs(&addrs) != 0) return false;
  bool local = false;
  for (ifaddrs* a = addrs; a != nullptr && !local; a = a->ifa_next) {
    if (a->ifa_addr == nullptr) continue;
    const int family = a->ifa_addr->sa_family;
    if (family != AF_INET && family != AF_INET6) continue;
    char text[NI_MAXHOST] = {};
    const socklen_t size = family == AF_INET ? sizeof(sockaddr_in) : sizeof(sockaddr_in6);
    if (getnameinfo(a->ifa_addr, size, text, sizeof(text), nullptr, 0, NI_NUMERICHOST) == 0)
      local = node == text;
  }
  freeifaddrs(addrs);
  return local;
}

std::string udevRule(const v1::WallFile& wall, const std::string& group) {
  if (wall.usb_pointers_size() == 0) return {};
  std::set<std::pair<uint32_t, uint32_t>> seen;
  std::string rules;
  for (const auto& p : wall.usb_pointers()) {
    if (!seen.insert({p.vendor_id(), p.product_id()}).second) continue;
    rules += fmt::format(
        "SUBSYSTEM==\"usb\", ENV{{DEVTYPE}}==\"usb_device\", ATTR{{idVendor}}==\"{:04x}\", "
        "ATTR{{idProduct}}==\"{:04x}\", ENV{{{}}}=\"1\"\n",
        p.vendor_id(), p.product_id(), kUsbPointerProperty);
  }
  std::string text = replaceAll(kUdevRuleTemplate, "@WALL@", wall.name());
  text = replaceAll(text, "@USB_GROUP@", group);
  return replaceAll(text, "@RULES@\n", rules);
}

std::string usbGroupRule(const std::string& group) {
  return fmt::format(
      "# metawall: the USB devices marked {0}=1 belong to group {1}, mode 0660, so that\n"
      "# metawall-stated (SupplementaryGroups={1}) can open them through libusb without root.\n"
      "# The marks come from {2} (written by `metawall-launch units` for a\n"
      "# wall's usb_pointers) or from a rule of the node's own that sets {0}=1 on a VID:PID;\n"
      "# its number orders this rule after them.\n"
      "SUBSYSTEM==\"usb\", ENV{{DEVTYPE}}==\"usb_device\", ENV{{{0}}}==\"1\", GROUP=\"{1}\", "
      "MODE=\"0660\"\n",
      kUsbPointerProperty, group, kUdevMarkRuleFile);
}

std::vector<GeneratedFile> packagedUnits(const std::filesystem::path& prefix) {
  UnitOptions o;
  o.node = "";
  o.bin_dir = prefix / "bin";
  o.config_dir = "/etc/metawall";
  o.doc_dir = prefix / METAWALL_INSTALL_REL_DOCDIR;
  o.gpu = "mesa";  // the DRM nodes: what every GPU driver's EGL opens (nvidia's needs more)
  o.nvidia_gpus = 1;
  auto header = [](std::string_view what) {
    return fmt::format(
        "# {}: the packaged default (no wall: each instance reads its environment file in\n"
        "# /etc/metawall). `metawall-launch units` writes a node's own units for its wall into\n"
        "# /etc/systemd/system, which take the place of these (same names).\n",
        what);
  };
  const std::filesystem::path units = "lib/systemd/system";
  std::vector<GeneratedFile> files;
  files.push_back({units / "metawall-stated.service",
                   daemonUnit(header("metawall-stated"), kStatedUnitTemplate, o)});
  files.push_back({units / "metawall-renderd@.service",
                   daemonUnit(header("metawall-renderd@"), kRenderdUnitTemplate, o)});
  files.push_back({units / "metawall-compositord@.service",
                   daemonUnit(header("metawall-compositord@"), kCompositordUnitTemplate, o)});
  files.push_back(
      {units / "metawall-webd.service", daemonUnit(header("metawall-webd"), kWebdUnitTemplate, o)});
  // A tracker's bridge opens no stream, so it gets no stream key: it reads untrusted datagrams
  // and needs only its device's key (a drop-in, as its template says).
  files.push_back({units / "metawall-bridge@.service",
                   header("metawall-bridge@") + fillTemplate(kBridgeUnitTemplate, o)});
  // No Wants= of instances: which ones run is the node's, and `systemctl enable
  // metawall-renderd@0` adds it to the target through the instance's WantedBy=metawall.target.
  std::string target = replaceAll(fillTemplate(kTargetTemplate, o), "Wants=@INSTANCES@\n", "");
  target = replaceAll(std::move(target), " of node @NODE@", " of this node");
  target = replaceAll(std::move(target), "@INSTANCES_COMMENT@", "the instances enabled on it");
  files.push_back({units / "metawall.target", target});
  files.push_back(
      {std::filesystem::path("lib/udev/rules.d") / kUdevGroupRuleFile, usbGroupRule(o.usb_group)});
  files.push_back({"lib/sysusers.d/metawall.conf", sysusersEntry(o.usb_group)});
  return files;
}

core::Result<NodeUnits> nodeUnits(const v1::WallFile& wall, const std::string& wall_text,
                                  const UnitOptions& o) {
  if (o.node.empty()) return core::Error("--node: a host name is required");
  if (o.gpu != "mesa" && o.gpu != "nvidia" && o.gpu != "none") {
    return core::Error(fmt::format("--gpu {}: must be mesa, nvidia or none", o.gpu));
  }
  if (o.gpu == "nvidia" && (o.nvidia_gpus < 1 || o.nvidia_gpus > 64)) {
    return core::Error(fmt::format("--nvidia-gpus {}: must be 1 to 64", o.nvidia_gpus));
  }
  NodeUnits u;
  std::set<std::string> hosts;
  for (const auto& r : wall.renderers()) {
    const std::string host = r.host().empty() ? "127.0.0.1" : r.host();
    hosts.insert(host);
    if (host == o.node) u.renderers.push_back(r.id());
  }
  for (const auto& c : wall.compositors()) {
    const std::string host = hostOf(c.listen());
    hosts.insert(host);
    if (host == o.node) u.compositors.push_back(c.id());
  }
  const std::string udp_host = hostOf(wall.stated().udp());
  const std::string query_host = hostOf(wall.stated().query());
  if (!udp_host.empty()) hosts.insert(udp_host);
  if (!query_host.empty()) hosts.insert(query_host);
  u.stated = udp_host == o.node || query_host == o.node;
  const std::string web_host = webHost(wall);
  if (!web_host.empty()) hosts.insert(web_host);
  u.webd = !web_host.empty() && web_host == o.node;
  std::sort(u.renderers.begin(), u.renderers.end());
  std::sort(u.compositors.begin(), u.compositors.end());
  // The master's thumbnail, for the page webd serves, where both run on this node.
  const bool thumbnail = u.webd && !u.compositors.empty() && u.compositors.front() == 0;
  if (!u.stated && u.renderers.empty() && u.compositors.empty() && !u.webd) {
    hosts.erase("");
    return core::Error(fmt::format("node {} runs no daemon of wall '{}' (its hosts: {})", o.node,
                                   wall.name(), fmt::join(hosts, ", ")));
  }

  const std::string wall_path = (o.config_dir / "wall.textproto").string();
  auto header = [&](std::string_view what) {
    return fmt::format("# {} on node {} of wall '{}' (written by metawall-launch units)\n", what,
                       o.node, wall.name());
  };
  auto unit = [&](std::string_view what, const char* text) {
    return daemonUnit(header(what), text, o);
  };

  u.files.push_back({"metawall/wall.textproto", wall_text});
  // The device keys of a signed wall as a credential: with DynamicUser= no file can belong to the
  // daemon's user, so the keys file stays root's alone (0600) and systemd hands the daemon a copy.
  // stated checks the devices' packets with them, webd signs its phones' packets.
  const auto addKeysDropIn = [&](const std::string& daemon) {
    if (wall.keys_file().empty()) return;
    const std::filesystem::path keys = wall.keys_file();
    const std::string source = keys.is_absolute() ? keys.string() : (o.config_dir / keys).string();
    u.files.push_back({fmt::format("systemd/{}.service.d/keys.conf", daemon),
                       header(daemon + "'s device keys") +
                           // The main unit's ExecStart= takes $METAWALL_KEYS_ARGS, so the drop-in
                           // does not repeat (and drift from) its command line.
                           fmt::format("[Service]\nLoadCredential=keys:{}\n"
                                       "Environment=\"METAWALL_KEYS_ARGS=--keys %d/keys\"\n",
                                       source)});
  };
  if (u.stated) {
    u.instances.push_back("metawall-stated.service");
    u.files.push_back(
        {"systemd/metawall-stated.service", unit("metawall-stated", kStatedUnitTemplate)});
    u.files.push_back({"metawall/stated.env", header("metawall-stated") +
                                                  envLine("METAWALL_WALL", wall_path) +
                                                  envLine("METAWALL_ARGS", "")});
    addKeysDropIn("metawall-stated");
    const std::string rule = udevRule(wall, o.usb_group);
    if (!rule.empty()) {
      u.files.push_back({std::filesystem::path("udev") / kUdevMarkRuleFile, rule});
      // The node's own copy of the packaged rule that gives marked pointers to the group: with
      // --usb-group it names that group, and an installation outside /usr (whose packaged rule
      // udev does not read) has one all the same. Same name: in /etc it masks the packaged one.
      u.files.push_back(
          {std::filesystem::path("udev") / kUdevGroupRuleFile, usbGroupRule(o.usb_group)});
    }
    u.files.push_back({"sysusers.d/metawall.conf", sysusersEntry(o.usb_group)});
  }
  if (!u.renderers.empty()) {
    u.files.push_back(
        {"systemd/metawall-renderd@.service", unit("metawall-renderd@", kRenderdUnitTemplate)});
  }
  for (uint32_t id : u.renderers) {
    u.instances.push_back(fmt::format("metawall-renderd@{}.service", id));
    u.files.push_back(
        {fmt::format("metawall/renderd-{}.env", id),
         header(fmt::format("metawall-renderd {}", id)) + envLine("METAWALL_WALL", wall_path) +
             envLine("METAWALL_DATASET", o.dataset_dir.string()) +
             envLine("METAWALL_MODE", wall::viewModeName(o.mode)) + envLine("METAWALL_ARGS", "")});
  }
  if (!u.compositors.empty()) {
    u.files.push_back({"systemd/metawall-compositord@.service",
                       unit("metawall-compositord@", kCompositordUnitTemplate)});
  }
  for (uint32_t id : u.compositors) {
    u.instances.push_back(fmt::format("metawall-compositord@{}.service", id));
    const bool thumb = thumbnail && id == 0;
    u.files.push_back({fmt::format("metawall/compositord-{}.env", id),
                       header(fmt::format("metawall-compositord {}", id)) +
                           envLine("METAWALL_WALL", wall_path) +
                           envLine("METAWALL_MODE", wall::viewModeName(o.mode)) +
                           envLine("METAWALL_OUT", o.compositor_out) +
                           envLine("METAWALL_ARGS",
                                   thumb ? fmt::format("--out thumb:{}", kWebThumbnailFile) : "")});
    if (thumb) {
      // webd is another dynamic user: the thumbnail lives in a runtime directory (not in the
      // private StateDirectory) that every user may read, and is written world-readable; a
      // restart keeps it, so the page keeps its picture meanwhile.
      const std::string dir = std::filesystem::path(kWebThumbnailDir).filename().string();
      u.files.push_back(
          {"systemd/metawall-compositord@0.service.d/thumbnail.conf",
           header("metawall-compositord 0's thumbnail for metawall-webd") +
               fmt::format("[Service]\nRuntimeDirectory={}\nRuntimeDirectoryMode=0755\n"
                           "RuntimeDirectoryPreserve=restart\nUMask=0022\n",
                           dir)});
    }
  }
  if (u.webd) {
    u.instances.push_back("metawall-webd.service");
    u.files.push_back({"systemd/metawall-webd.service", unit("metawall-webd", kWebdUnitTemplate)});
    addKeysDropIn("metawall-webd");
    u.files.push_back(
        {"metawall/webd.env",
         header("metawall-webd") + envLine("METAWALL_WALL", wall_path) +
             envLine("METAWALL_ARGS",
                     thumbnail ? fmt::format("--thumbnail {}", kWebThumbnailFile) : "")});
  }
  std::string target = replaceAll(fillTemplate(kTargetTemplate, o), "@NODE@", o.node);
  target = replaceAll(std::move(target), "@INSTANCES_COMMENT@",
                      fmt::format("{} unit(s)", u.instances.size()));
  target =
      replaceAll(std::move(target), "@INSTANCES@", fmt::format("{}", fmt::join(u.instances, " ")));
  u.files.push_back({"systemd/metawall.target", target});
  return u;
}

core::Status writeFiles(const std::vector<GeneratedFile>& files, const std::filesystem::path& dir) {
  for (const auto& f : files) {
    const auto path = dir / f.path;
    std::error_code ec;
    std::filesystem::create_directories(path.parent_path(), ec);
    if (ec) return core::Error(fmt::format("{}: {}", path.parent_path().string(), ec.message()));
    if (auto s = core::writeFileAtomic(path, f.content); !s) return s;
  }
  return {};
}

core::Result<bool> ensureStreamKey(const std::filesystem::path& path) {
  std::error_code ec;
  if (std::filesystem::exists(path, ec)) {
    // Kept, but only if the daemons will take it: a key they would refuse is said now, not at
    // their first start on every node.
    auto key = auth::loadStreamKey(path);
    if (!key) return key.error().context("the wall's stream key (kept; fix or remove it)");
    return false;
  }
  std::filesystem::create_directories(path.parent_path(), ec);
  if (ec) return core::Error(fmt::format("{}: {}", path.parent_path().string(), ec.message()));
  auto key = auth::writeNewStreamKey(path);
  if (!key) return key.error();
  return true;
}

}  // namespace metawall::launch
