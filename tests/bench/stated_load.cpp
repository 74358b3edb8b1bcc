// metawall_stated_load: simulates many handhelds against a running metawall-stated on loopback
// (make bench, tests/bench/stated.sh). One thread seals packets (HMAC-SHA256 under each device's
// key, or unsigned) and sends them as fast as it can over several UDP sockets with sendmmsg(2);
// another times snapshot queries (a new frame each, so every query latches) under that load.
// When the time is up it checks that the current snapshot shows every device's last packet sent
// under load; then it sends each device one more, paced so none is lost, and checks again.
//
//   metawall_stated_load --write-keys FILE --devices N        writes a keys file and exits
//   metawall_stated_load --udp HOST:PORT --query ADDR [--keys FILE] [--devices N] [--seconds S]
//                        [--sockets K] [--batch B] [--no-load] [--rate PPS] [--latched]
// --rate paces the handhelds to PPS packets/s in all (the load a wall is sized for), so that the
// query latency is measured under that load rather than with every core saturated. --latched
// asks for frame 1 every time, latched once every device has a state: the round trip of bytes
// latched already, the transport's part.
// Prints "key: value" lines.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/syscall.h>
#include <sys/un.h>
#include <unistd.h>

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <google/protobuf/arena.h>

#include "metawall/state/packet_codec.h"
#include "metawall/state/query_client.h"
#include "metawall/wall/wall_file.h"

namespace {

using namespace metawall;
using Clock = std::chrono::steady_clock;

struct Args {
  std::string udp, query, keys, write_keys;
  uint32_t devices = 1000;
  double seconds = 5;
  int sockets = 8;
  int batch = 32;
  bool no_load = false;
  bool latched = false;  // ask for one frame over and over: stated sends bytes already latched
  int threads = 1;
  int nice = 0;
  double rate = 0;  // packets/s over all senders; 0 = as fast as they can
};

bool parse(int argc, char** argv, Args& a) {
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    const auto value = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
    if (k == "--udp")
      a.udp = value();
    else if (k == "--query")
      a.query = value();
    else if (k == "--keys")
      a.keys = value();
    else if (k == "--write-keys")
      a.write_keys = value();
    else if (k == "--devices")
      a.devices = static_cast<uint32_t>(std::stoul(value()));
    else if (k == "--seconds")
      a.seconds = std::stod(value());
    else if (k == "--sockets")
      a.sockets = std::max(1, std::stoi(value()));
    else if (k == "--batch")
      a.batch = std::clamp(std::stoi(value()), 1, 1024);
    else if (k == "--no-load")
      a.no_load = true;
    else if (k == "--latched")
      a.latched = true;
    else if (k == "--threads")
      a.threads = std::clamp(std::stoi(value()), 1, 16);
    else if (k == "--rate")
      a.rate = std::max(0.0, std::stod(value()));
    else if (k == "--nice")
      a.nice = std::clamp(std::stoi(value()), 0, 19);
    else {
      fmt::print(stderr, "metawall_stated_load: unknown argument '{}'\n", k);
      return false;
    }
  }
  return true;
}

struct Device {
  uint32_t id;
  uint64_t sequence = 0;   // of the last packet sealed
  uint64_t last_sent = 0;  // of the last packet the kernel took (sendmmsg counted it)
  std::unique_ptr<auth::HmacSha256> key;  // nullptr: unsigned
  v1::HandheldPacket packet;
};

// A raw framed query connection (4-byte little-endian length, then the message), so that the
// round trip is timed up to the last byte of the response, apart from the client's parsing.
class RawQuery {
 public:
  bool connect(const std::string& address) {
    if (address.rfind("unix:", 0) == 0) {
      fd_ = ::socket(AF_UNIX, SOCK_STREAM, 0);
      sockaddr_un to{};
      to.sun_family = AF_UNIX;
      const std::string path = address.substr(5);
      if (path.size() >= sizeof(to.sun_path)) return false;
      std::memcpy(to.sun_path, path.c_str(), path.size() + 1);
      return ::connect(fd_, reinterpret_cast<sockaddr*>(&to), sizeof(to)) == 0;
    }
    auto hp = core::parseHostPort(address.rfind("tcp:", 0) == 0 ? address.substr(4) : address);
    if (!hp) return false;
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    int one = 1;
    ::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(hp->port);
    inet_pton(AF_INET, hp->host == "localhost" ? "127.0.0.1" : hp->host.c_str(), &to.sin_addr);
    return ::connect(fd_, reinterpret_cast<sockaddr*>(&to), sizeof(to)) == 0;
  }
  ~RawQuery() {
    if (fd_ >= 0) ::close(fd_);
  }
  // Sends `request`, reads one whole response into `response`.
  bool call(const v1::QueryRequest& request, std::string& response) {
    std::string out = request.SerializeAsString();
    const uint32_t n = static_cast<uint32_t>(out.size());
    const char header[4] = {static_cast<char>(n), static_cast<char>(n >> 8),
                            static_cast<char>(n >> 16), static_cast<char>(n >> 24)};
    out.insert(0, header, 4);
    if (::send(fd_, out.data(), out.size(), 0) != static_cast<ssize_t>(out.size())) return false;
    uint8_t len[4];
    if (!readAll(len, 4)) return false;
    const uint32_t size = len[0] | len[1] << 8 | len[2] << 16 | static_cast<uint32_t>(len[3]) << 24;
    response.resize(size);
    return readAll(reinterpret_cast<uint8_t*>(response.data()), size);
  }

 private:
  bool readAll(uint8_t* p, size_t n) {
    while (n > 0) {
      const ssize_t r = ::recv(fd_, p, n, 0);
      if (r <= 0) return false;
      p += r;
      n -= static_cast<size_t>(r);
    }
    return true;
  }
  int fd_ = -1;
};

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size())))];
}

}  // namespace

int main(int argc, char** argv) {
  Args args;
  if (!parse(argc, argv, args)) return 2;
  if (!args.write_keys.empty()) {
    std::FILE* f = std::fopen(args.write_keys.c_str(), "w");
    if (f == nullptr) return 1;
    std::mt19937_64 rng(1);
    for (uint32_t d = 1; d <= args.devices; ++d) {
      std::fprintf(f, "%u ", d);
      for (int i = 0; i < 4; ++i)
        std::fprintf(f, "%016llx", static_cast<unsigned long long>(rng()));
      std::fprintf(f, "\n");
    }
    return std::fclose(f) == 0 ? 0 : 1;
  }
  auto target = core::parseHostPort(args.udp);
  if (!target) {
    fmt::print(stderr, "metawall_stated_load: --udp: {}\n", target.error().message());
    return 2;
  }
  state::KeyTable keys;
  if (!args.keys.empty()) {
    auto k = state::loadKeysFile(args.keys);
    if (!k) {
      fmt::print(stderr, "metawall_stated_load: {}\n", k.error().message());
      return 2;
    }
    keys = std::move(*k);
  }
  std::vector<Device> devices(args.devices);
  const uint64_t boot = static_cast<uint64_t>(Clock::now().time_since_epoch().count());
  for (uint32_t i = 0; i < args.devices; ++i) {
    Device& d = devices[i];
    d.id = i + 1;
    if (auto it = keys.find(d.id); it != keys.end()) {
      d.key = std::make_unique<auth::HmacSha256>(it->second);
    }
    d.packet.set_version(state::kWireVersion);
    d.packet.set_device_id(d.id);
    d.packet.set_boot_id(boot);
    for (int a = 0; a < 3; ++a) {
      auto* axis = d.packet.add_axes();
      axis->set_x(a == 0 ? 1.f : 0.f);
      axis->set_y(a == 1 ? 1.f : 0.f);
    }
    d.packet.set_zoom(1);
  }

  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(target->port);
  inet_pton(AF_INET, target->host == "localhost" ? "127.0.0.1" : target->host.c_str(),
            &to.sin_addr);
  std::vector<int> fds;
  for (int s = 0; s < args.sockets; ++s) {
    const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
    int sndbuf = 4 << 20;
    ::setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &sndbuf, sizeof(sndbuf));
    ::connect(fd, reinterpret_cast<sockaddr*>(&to), sizeof(to));
    fds.push_back(fd);
  }

  const auto seal = [&](Device& d, std::string& out) {
    d.packet.set_sequence(++d.sequence);
    // Stamped with the wall clock, as a handheld stamps it: signed packets must be within
    // stated's clock skew (device_table.h).
    d.packet.set_send_time_us(
        static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                  std::chrono::system_clock::now().time_since_epoch())
                                  .count()));
    d.packet.set_gaze_x(static_cast<float>(d.sequence % 1000) / 1000.f);
    d.packet.set_gaze_y(static_cast<float>(d.id % 1000) / 1000.f);
    state::sealPacket(d.packet, d.key.get(), out);
  };

  std::atomic<bool> running{true};
  std::atomic<uint64_t> sent{0};
  std::atomic<uint64_t> send_errors{0};
  // Sender t owns devices t, t + T, ... and sockets t, t + T, ...
  const auto send_loop = [&](size_t t, size_t threads) {
    if (args.no_load) return;
    // The handhelds stand for other machines; --nice lets them yield to the timed query client
    // on a small box (a renderer on its own node would not compete with them at all).
    if (args.nice > 0)
      ::setpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid)), args.nice);
    const size_t batch = static_cast<size_t>(args.batch);
    std::vector<std::string> bufs(batch);
    std::vector<iovec> iov(batch);
    std::vector<mmsghdr> msgs(batch);
    std::vector<std::pair<Device*, uint64_t>> sealed(batch);
    size_t next_device = t;
    size_t next_socket = t % fds.size();
    uint64_t my_sent = 0, my_errors = 0;
    const double my_rate = args.rate / static_cast<double>(threads);
    const auto started = Clock::now();
    while (running.load(std::memory_order_relaxed)) {
      if (my_rate > 0) {
        const auto due = started + std::chrono::duration_cast<Clock::duration>(
                                       std::chrono::duration<double>(my_sent / my_rate));
        if (due > Clock::now()) std::this_thread::sleep_until(due);
      }
      for (size_t i = 0; i < batch; ++i) {
        seal(devices[next_device], bufs[i]);
        sealed[i] = {&devices[next_device], devices[next_device].sequence};
        next_device += threads;
        if (next_device >= devices.size()) next_device = t;
        iov[i] = {bufs[i].data(), bufs[i].size()};
        msgs[i] = {};
        msgs[i].msg_hdr.msg_iov = &iov[i];
        msgs[i].msg_hdr.msg_iovlen = 1;
      }
      const int n = ::sendmmsg(fds[next_socket], msgs.data(), static_cast<unsigned>(batch), 0);
      next_socket += threads;
      if (next_socket >= fds.size()) next_socket = t % fds.size();
      if (n > 0) my_sent += static_cast<uint64_t>(n);
      for (int i = 0; i < n; ++i)
        sealed[static_cast<size_t>(i)].first->last_sent = sealed[static_cast<size_t>(i)].second;
      if (n < static_cast<int>(batch)) {
        ++my_errors;
        // Packets not sent keep their sequence numbers used: the next ones are higher anyway.
      }
    }
    sent += my_sent;
    send_errors += my_errors;
  };
  std::vector<std::thread> senders;
  for (int t = 0; t < args.threads; ++t) {
    senders.emplace_back(send_loop, static_cast<size_t>(t), static_cast<size_t>(args.threads));
  }
  const auto join_senders = [&] {
    running = false;
    for (auto& t : senders) t.join();
  };

  // Queries: a new frame each time, so that every query latches a snapshot of all devices.
  std::vector<double> latencies_us, parse_us;
  uint64_t query_errors = 0;
  uint64_t frame = 0;
  size_t last_response_bytes = 0;
  {
    RawQuery query;
    if (!query.connect(args.query)) {
      fmt::print(stderr, "metawall_stated_load: cannot connect to {}\n", args.query);
      join_senders();
      return 1;
    }
    if (args.no_load) {
      // Give every device a state first, so the snapshots are as large as under load.
      std::string buf;
      for (auto& d : devices) {
        seal(d, buf);
        ::send(fds[d.id % fds.size()], buf.data(), buf.size(), 0);
        if (d.id % 100 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    } else if (args.latched) {
      // Frame 1 is latched by the first query: wait until the senders have given every device
      // a state, so that the bytes sent over and over are a whole snapshot, not an empty one.
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
    std::string response;
    v1::QueryRequest request;
    const auto end = Clock::now() + std::chrono::duration<double>(args.seconds);
    while (Clock::now() < end) {
      // --latched: what the other renderers of a frame get, whose snapshot the first latched.
      request.set_snapshot_frame(args.latched ? 1 : frame + 1);
      ++frame;
      const auto t0 = Clock::now();
      if (!query.call(request, response)) {
        ++query_errors;
        break;
      }
      const auto t1 = Clock::now();
      latencies_us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
      last_response_bytes = response.size();
      // What a renderer pays on top to parse it (into an arena, the cheaper way).
      if (frame % 16 == 0) {
        google::protobuf::Arena arena;
        auto* parsed = google::protobuf::Arena::CreateMessage<v1::QueryResponse>(&arena);
        const bool ok = parsed->ParseFromString(response) && parsed->has_snapshot();
        parse_us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t1).count());
        if (!ok) ++query_errors;
      }
      std::this_thread::sleep_for(std::chrono::microseconds(500));
    }
  }
  join_senders();
  const double seconds = args.seconds;

  auto client = state::QueryClient::connect(args.query, 5000);
  if (!client) {
    fmt::print(stderr, "metawall_stated_load: {}\n", client.error().message());
    return 1;
  }
  // Each device's sequence numbers as the current snapshot shows them.
  std::vector<uint64_t> shown(devices.size() + 1, 0);
  size_t snapshot_bytes = 0;
  const auto show = [&]() -> bool {
    auto current = client->current();
    if (!current) return false;
    snapshot_bytes = current->ByteSizeLong();
    std::fill(shown.begin(), shown.end(), 0);
    for (const auto& ds : current->devices()) {
      if (ds.device_id() >= 1 && ds.device_id() <= devices.size()) {
        shown[ds.device_id()] = ds.packet().sequence();
      }
    }
    return true;
  };
  // The newest state under load: what the snapshot shows once stated has read what was sent
  // (100 ms) is each device's last packet that the kernel took. A datagram the kernel dropped
  // for a full socket buffer (lost_in_kernel) can make a device show its previous one.
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  if (!show()) {
    fmt::print(stderr, "metawall_stated_load: the query after the load failed\n");
    return 1;
  }
  uint32_t newest_under_load = 0;
  for (const auto& d : devices) newest_under_load += shown[d.id] == d.last_sent ? 1 : 0;

  // Then the last packet of every device, paced so that no socket buffer overflows.
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  std::string buf;
  for (auto& d : devices) {
    seal(d, buf);
    ::send(fds[d.id % fds.size()], buf.data(), buf.size(), 0);
    ++sent;
    if (d.id % 50 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));

  auto stats = client->stats();
  if (!show() || !stats) {
    fmt::print(stderr, "metawall_stated_load: final queries failed\n");
    return 1;
  }
  uint32_t newest_ok = 0;
  for (const auto& d : devices) newest_ok += shown[d.id] == d.sequence ? 1 : 0;

  fmt::print("mode: {}\n", args.no_load ? "no-load" : (keys.empty() ? "unsigned" : "signed"));
  fmt::print("devices: {}\n", devices.size());
  fmt::print("seconds: {:.2f}\n", seconds);
  fmt::print("sent: {}\n", sent.load());
  fmt::print("sent_per_s: {:.0f}\n", static_cast<double>(sent.load()) / seconds);
  fmt::print("send_calls_short: {}\n", send_errors.load());
  fmt::print("received: {}\n", stats->packets_received());
  fmt::print("accepted: {}\n", stats->packets_accepted());
  fmt::print("accepted_per_s: {:.0f}\n", static_cast<double>(stats->packets_accepted()) / seconds);
  fmt::print("lost_in_kernel: {}\n",
             sent > stats->packets_received() ? sent - stats->packets_received() : 0);
  std::string drops;
  for (const auto& [reason, n] : stats->dropped()) drops += fmt::format(" {}={}", reason, n);
  fmt::print("dropped:{}\n", drops.empty() ? " none" : drops);
  fmt::print("newest_state_ok: {}/{}\n", newest_ok, devices.size());
  if (!args.no_load) {
    fmt::print("newest_state_under_load: {}/{}\n", newest_under_load, devices.size());
  }
  fmt::print("queries: {}\n", latencies_us.size());
  fmt::print("query_errors: {}\n", query_errors);
  fmt::print("query_p50_us: {:.1f}\n", percentile(latencies_us, 0.50));
  fmt::print("query_p99_us: {:.1f}\n", percentile(latencies_us, 0.99));
  fmt::print("query_max_us: {:.1f}\n", percentile(latencies_us, 1.0));
  fmt::print("snapshot_bytes: {}\n", snapshot_bytes);
  fmt::print("last_response_bytes: {}\n", last_response_bytes);
  fmt::print("client_parse_p50_us: {:.1f}\n", percentile(parse_us, 0.50));
  for (int fd : fds) ::close(fd);
  return 0;
}
