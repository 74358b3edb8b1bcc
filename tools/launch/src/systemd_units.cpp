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

}  // namespace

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
        "ATTR{{idProduct}}==\"{:04x}\", GROUP=\"{}\", MODE=\"0660\"\n",
        p.vendor_id(), p.product_id(), group);
  }
  std::string text = replaceAll(kUdevRuleTemplate, "@WALL@", wall.name());
  text = replaceAll(text, "@USB_GROUP@", group);
  return replaceAll(text, "@RULES@\n", rules);
}

core::Result<NodeUnits> nodeUnits(const v1::WallFile& wall, const std::string& wall_text,
                                  const UnitOptions& o) {
  if (!wall::parseViewMode(o.mode)) {
    return core::Error(fmt::format("--mode {}: must be foveated or fullres", o.mode));
  }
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
  std::sort(u.renderers.begin(), u.renderers.end());
  std::sort(u.compositors.begin(), u.compositors.end());
  if (!u.stated && u.renderers.empty() && u.compositors.empty()) {
    hosts.erase("");
    return core::Error(fmt::format("node {} runs no daemon of wall '{}' (its hosts: {})", o.node,
                                   wall.name(), fmt::join(hosts, ", ")));
  }

  const std::string bin = o.bin_dir.string();
  const std::string cfg = o.config_dir.string();
  const std::string wall_path = (o.config_dir / "wall.textproto").string();
  auto fill = [&](std::string text) {
    text = replaceAll(std::move(text), "@BIN_DIR@", bin);
    text = replaceAll(std::move(text), "@CONFIG_DIR@", cfg);
    text = replaceAll(std::move(text), "@DOC_DIR@", o.doc_dir.string());
    text = replaceAll(std::move(text), "@GPU_DEVICES@\n", gpuDeviceLines(o));
    return replaceAll(std::move(text), "@USB_GROUP@", o.usb_group);
  };
  auto header = [&](std::string_view what) {
    return fmt::format("# {} on node {} of wall '{}' (written by metawall-launch units)\n", what,
                       o.node, wall.name());
  };
  // Every daemon unit: where its stream key comes from, said where an operator reads the unit.
  const std::string key_path = (o.config_dir / kStreamKeyFile).string();
  auto unit = [&](std::string_view what, std::string text) {
    text = fill(std::move(text));
    const std::string service = "[Service]\n";
    // Every template has one (deploy/systemd); the unit tests check that each unit loads the key.
    const size_t at = text.find(service);
    if (at != std::string::npos) {
      text.insert(at + service.size(),
                  fmt::format("LoadCredential={}:{}\n", auth::kStreamKeyCredential, key_path));
    }
    return header(what) +
           fmt::format(
               "# Stream key: LoadCredential= below hands the daemon {0} as its credential\n"
               "# '{1}' ($CREDENTIALS_DIRECTORY/{1}). The key must be copied to every node of the\n"
               "# wall, at that same path, mode 0600, owned by root: the daemons prove it to each\n"
               "# other on every stream and refuse one with another key. To rotate it: delete it,\n"
               "# run metawall-launch units again, copy the new key to every node, then restart\n"
               "# metawall.target on all nodes together.\n",
               key_path, auth::kStreamKeyCredential) +
           text;
  };

  u.files.push_back({"metawall/wall.textproto", wall_text});
  if (u.stated) {
    u.instances.push_back("metawall-stated.service");
    u.files.push_back(
        {"systemd/metawall-stated.service", unit("metawall-stated", kStatedUnitTemplate)});
    u.files.push_back({"metawall/stated.env", header("metawall-stated") +
                                                  envLine("METAWALL_WALL", wall_path) +
                                                  envLine("METAWALL_ARGS", "")});
    if (!wall.keys_file().empty()) {
      // The device keys as a credential: with DynamicUser= no file can belong to stated's user,
      // so the keys file stays root's alone (0600) and systemd hands stated a copy.
      const std::filesystem::path keys = wall.keys_file();
      const std::string source =
          keys.is_absolute() ? keys.string() : (o.config_dir / keys).string();
      u.files.push_back({"systemd/metawall-stated.service.d/keys.conf",
                         header("metawall-stated's device keys") +
                             // The main unit's ExecStart= takes $METAWALL_KEYS_ARGS, so the drop-in
                             // does not repeat (and drift from) its command line.
                             fmt::format("[Service]\nLoadCredential=keys:{}\n"
                                         "Environment=\"METAWALL_KEYS_ARGS=--keys %d/keys\"\n",
                                         source)});
    }
    const std::string rule = udevRule(wall, o.usb_group);
    if (!rule.empty()) u.files.push_back({"udev/70-metawall-usb-pointers.rules", rule});
    u.files.push_back({"sysusers.d/metawall.conf",
                       fmt::format("# The group of metawall's USB pointers (udev rule, "
                                   "metawall-stated's SupplementaryGroups=)\ng {} -\n",
                                   o.usb_group)});
  }
  if (!u.renderers.empty()) {
    u.files.push_back(
        {"systemd/metawall-renderd@.service", unit("metawall-renderd@", kRenderdUnitTemplate)});
  }
  for (uint32_t id : u.renderers) {
    u.instances.push_back(fmt::format("metawall-renderd@{}.service", id));
    u.files.push_back({fmt::format("metawall/renderd-{}.env", id),
                       header(fmt::format("metawall-renderd {}", id)) +
                           envLine("METAWALL_WALL", wall_path) +
                           envLine("METAWALL_DATASET", o.dataset_dir.string()) +
                           envLine("METAWALL_MODE", o.mode) + envLine("METAWALL_ARGS", "")});
  }
  if (!u.compositors.empty()) {
    u.files.push_back({"systemd/metawall-compositord@.service",
                       unit("metawall-compositord@", kCompositordUnitTemplate)});
  }
  for (uint32_t id : u.compositors) {
    u.instances.push_back(fmt::format("metawall-compositord@{}.service", id));
    u.files.push_back({fmt::format("metawall/compositord-{}.env", id),
                       header(fmt::format("metawall-compositord {}", id)) +
                           envLine("METAWALL_WALL", wall_path) + envLine("METAWALL_MODE", o.mode) +
                           envLine("METAWALL_OUT", o.compositor_out) +
                           envLine("METAWALL_ARGS", "")});
  }
  std::string target = replaceAll(kTargetTemplate, "@NODE@", o.node);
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
