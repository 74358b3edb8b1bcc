#include "metawall/launch/loopback_wall.h"
#include "metawall/core/file_io.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

#include <fmt/format.h>
#include <google/protobuf/text_format.h>

namespace metawall::launch {
namespace {

// Owns the sockets bound while ports are picked.
class HeldSockets {
 public:
  ~HeldSockets() {
    for (int fd : fds_) ::close(fd);
  }
  core::Result<uint16_t> bindFree(int type) {
    const int fd = ::socket(AF_INET, type | SOCK_CLOEXEC, 0);
    if (fd < 0) return core::Error(fmt::format("socket: {}", std::strerror(errno)));
    fds_.push_back(fd);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    addr.sin_port = 0;
    if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
      return core::Error(fmt::format("bind 127.0.0.1:0: {}", std::strerror(errno)));
    }
    socklen_t len = sizeof(addr);
    if (::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
      return core::Error(fmt::format("getsockname: {}", std::strerror(errno)));
    }
    return ntohs(addr.sin_port);
  }

 private:
  std::vector<int> fds_;
};

uint32_t maxId(const auto& entries) {
  uint32_t n = 0;
  for (const auto& e : entries) n = std::max(n, e.id() + 1);
  return n;
}

}  // namespace

core::Result<LoopbackPorts> pickLoopbackPorts(const v1::WallFile& wall) {
  HeldSockets held;
  LoopbackPorts p;
  auto pick = [&](int type, uint16_t& out) -> core::Status {
    auto port = held.bindFree(type);
    if (!port) return port.error().context("picking a free loopback port");
    out = *port;
    return {};
  };
  if (auto s = pick(SOCK_DGRAM, p.stated_udp); !s) return s.error();
  if (auto s = pick(SOCK_STREAM, p.stated_query); !s) return s.error();
  if (auto s = pick(SOCK_STREAM, p.stated_http); !s) return s.error();
  p.compositor_listen.resize(maxId(wall.compositors()));
  p.compositor_metrics.resize(maxId(wall.compositors()));
  p.renderer_metrics.resize(maxId(wall.renderers()));
  for (auto& port : p.compositor_listen) {
    if (auto s = pick(SOCK_STREAM, port); !s) return s.error();
  }
  for (auto& port : p.compositor_metrics) {
    if (auto s = pick(SOCK_STREAM, port); !s) return s.error();
  }
  for (auto& port : p.renderer_metrics) {
    if (auto s = pick(SOCK_STREAM, port); !s) return s.error();
  }
  return p;
}

v1::WallFile loopbackWall(const v1::WallFile& wall, const LoopbackPorts& ports,
                          const std::filesystem::path& wall_dir) {
  v1::WallFile out = wall;
  auto* stated = out.mutable_stated();
  stated->set_udp(fmt::format("127.0.0.1:{}", ports.stated_udp));
  stated->set_query(fmt::format("tcp:127.0.0.1:{}", ports.stated_query));
  stated->set_http(fmt::format("127.0.0.1:{}", ports.stated_http));
  for (auto& r : *out.mutable_renderers()) {
    r.set_host("127.0.0.1");
    r.set_metrics_port(ports.renderer_metrics.at(r.id()));
  }
  for (auto& c : *out.mutable_compositors()) {
    c.set_listen(fmt::format("127.0.0.1:{}", ports.compositor_listen.at(c.id())));
    c.set_metrics_port(ports.compositor_metrics.at(c.id()));
  }
  if (!out.keys_file().empty() && std::filesystem::path(out.keys_file()).is_relative()) {
    out.set_keys_file((std::filesystem::absolute(wall_dir) / out.keys_file()).lexically_normal());
  }
  return out;
}

v1::WallFile liveWall(const v1::WallFile& wall, bool web, const std::string& web_listen) {
  v1::WallFile out = wall;
  out.clear_compositors();
  const v1::Compositor* master = nullptr;
  for (const auto& c : wall.compositors()) {
    if (c.id() == 0) master = &c;
  }
  auto* only = out.add_compositors();
  if (master != nullptr) *only = *master;
  only->set_id(0);
  only->clear_tiles();
  for (const auto& c : wall.compositors()) {
    for (const auto& t : c.tiles()) *only->add_tiles() = t;
  }
  if (!web) {
    out.clear_web();
    return out;
  }
  auto* w = out.mutable_web();
  w->set_listen(web_listen);
  w->set_host("127.0.0.1");
  w->clear_public_url();
  if (w->first_device() == 0) w->set_first_device(kDefaultWebFirstDevice);
  if (w->max_phones() == 0) w->set_max_phones(kDefaultWebMaxPhones);
  return out;
}

core::Status writeWallFile(const v1::WallFile& wall, const std::filesystem::path& path) {
  std::string text;
  if (!google::protobuf::TextFormat::PrintToString(wall, &text)) {
    return core::Error(fmt::format("{}: cannot print the wall file", path.string()));
  }
  text = "# Written by metawall-launch: a copy of the wall file with loopback ports.\n" + text;
  return core::writeFileAtomic(path, text);
}

}  // namespace metawall::launch
