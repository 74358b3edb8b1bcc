#include "compositord_harness.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>

#include <fmt/format.h>

#include "metawall/wall/wall_file.h"
#include "run_program.h"

namespace metawall::testing {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

DaemonProcess::DaemonProcess(std::vector<std::string> argv, fs::path log,
                             std::vector<std::string> env)
    : log_(std::move(log)) {
  const int fd = ::open(log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_ = fork();
  if (pid_ == 0) {
    // Dies with the test, even when the test itself crashes or is killed.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    const int null_fd = ::open("/dev/null", O_RDONLY);
    dup2(null_fd, STDIN_FILENO);
    dup2(fd, STDOUT_FILENO);
    dup2(fd, STDERR_FILENO);
    for (const auto& e : env) putenv(const_cast<char*>(e.c_str()));
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  ::close(fd);
}

DaemonProcess::~DaemonProcess() {
  if (pid_ > 0 && !exited_) {
    kill(pid_, SIGKILL);
    waitpid(pid_, &status_, 0);
  }
}

bool DaemonProcess::running() {
  if (pid_ <= 0 || exited_) return false;
  if (waitpid(pid_, &status_, WNOHANG) == pid_) exited_ = true;
  return !exited_;
}

std::optional<int> DaemonProcess::wait(std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (running()) {
    if (std::chrono::steady_clock::now() > end) return std::nullopt;
    std::this_thread::sleep_for(5ms);
  }
  if (pid_ <= 0) return std::nullopt;
  return WIFEXITED(status_) ? WEXITSTATUS(status_) : -1;
}

std::optional<int> DaemonProcess::stop(int signo, std::chrono::milliseconds timeout) {
  if (running()) kill(pid_, signo);
  return wait(timeout);
}

std::string DaemonProcess::log() const {
  std::ifstream in(log_);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::optional<Ports> waitForPortFile(const fs::path& path, std::chrono::milliseconds timeout) {
  auto file = waitForPortFile(path, {"listen", "metrics"}, timeout);
  if (!file) return std::nullopt;
  const auto listen = file->port("listen"), metrics = file->port("metrics");
  if (!listen || !metrics) return std::nullopt;
  return Ports{*listen, *metrics};
}

std::string testWallText(const TestWallSpec& s) {
  std::string t = fmt::format(
      "name: \"test\"\ncolumns: {}\nrows: {}\ntile_width_px: {}\ntile_height_px: {}\n"
      "width_m: 2.0\nheight_m: 1.5\nviewer_distance_m: 2.0\n"
      "frames_in_flight: {}\nframe_deadline_ms: {}\nbackground_rgb: {}\n",
      s.columns, s.rows, s.tile_w, s.tile_h, s.frames_in_flight, s.deadline_ms, s.background_rgb);
  for (int scale : s.scales) t += fmt::format("levels {{ scale: {} }}\n", scale);
  for (int r = 0; r < s.renderers; ++r) t += fmt::format("renderers {{ id: {} }}\n", r);
  std::vector<std::vector<std::pair<int, int>>> comps = s.compositors;
  if (comps.empty()) {
    comps.emplace_back();
    for (int row = 0; row < s.rows; ++row) {
      for (int col = 0; col < s.columns; ++col) comps[0].push_back({col, row});
    }
  }
  for (size_t c = 0; c < comps.size(); ++c) {
    t += fmt::format("compositors {{ id: {} listen: \"127.0.0.1:0\"", c);
    for (auto [col, row] : comps[c]) {
      t += fmt::format(" tiles {{ column: {} row: {} }}", col, row);
    }
    t += " }\n";
  }
  return t;
}

v1::WallFile writeTestWall(const TestWallSpec& spec, const fs::path& dir, fs::path* path) {
  *path = dir / "wall.textproto";
  std::ofstream(*path) << testWallText(spec);
  auto wall = wall::loadWallFile(path->string());
  if (!wall) {
    fmt::print(stderr, "test wall: {}\n", wall.error().message());
    return {};
  }
  return *wall;
}

std::shared_ptr<const auth::StreamKey> writeTestStreamKey(const fs::path& path) {
  auto key = auth::writeNewStreamKey(path);
  if (!key) {
    fmt::print(stderr, "test stream key: {}\n", key.error().message());
    return nullptr;
  }
  return std::make_shared<const auth::StreamKey>(std::move(*key));
}

// ---------------------------------------------------------------------------------------------

std::unique_ptr<TestStream> TestStream::adopt(int fd) {
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
  return std::unique_ptr<TestStream>(new TestStream(fd));
}

std::unique_ptr<TestStream> TestStream::connect(uint16_t port) {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return nullptr;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    ::close(fd);
    return nullptr;
  }
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
  return std::unique_ptr<TestStream>(new TestStream(fd));
}

TestStream::~TestStream() {
  close();
}

void TestStream::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

bool TestStream::sendRaw(const std::string& bytes) {
  size_t done = 0;
  // Bounded: a peer that stops reading fails the send after 2 s instead of hanging the test.
  while (fd_ >= 0 && done < bytes.size()) {
    pollfd p{fd_, POLLOUT, 0};
    if (poll(&p, 1, 2000) <= 0) return false;
    const ssize_t n =
        ::send(fd_, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) continue;
    if (n <= 0) return false;
    done += static_cast<size_t>(n);
  }
  return done == bytes.size();
}

ssize_t TestStream::sendSome(std::string_view bytes) {
  if (fd_ < 0) return -1;
  const ssize_t n = ::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
  if (n >= 0) return n;
  return errno == EAGAIN || errno == EWOULDBLOCK ? 0 : -1;
}

bool TestStream::send(const v1::StreamMessage& message) {
  const std::string body = message.SerializeAsString();
  std::string frame(4, '\0');
  const uint32_t n = static_cast<uint32_t>(body.size());
  for (int i = 0; i < 4; ++i) frame[i] = static_cast<char>((n >> (8 * i)) & 0xFF);
  return sendRaw(frame + body);
}

std::optional<v1::StreamMessage> TestStream::receive(std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  bool polled = false;
  while (true) {
    if (buffer_.size() >= 4) {
      uint32_t n = 0;
      for (int i = 0; i < 4; ++i) n |= uint32_t{static_cast<uint8_t>(buffer_[i])} << (8 * i);
      if (buffer_.size() >= 4 + size_t{n}) {
        v1::StreamMessage m;
        const bool ok = m.ParseFromArray(buffer_.data() + 4, static_cast<int>(n));
        buffer_.erase(0, 4 + size_t{n});
        if (!ok) return std::nullopt;
        return m;
      }
    }
    if (fd_ < 0 || closed_) return std::nullopt;
    // The socket is polled at least once, so that a zero timeout still reads what has arrived.
    const auto left = std::max(
        std::chrono::milliseconds(0),
        std::chrono::ceil<std::chrono::milliseconds>(end - std::chrono::steady_clock::now()));
    if (polled && left.count() == 0) return std::nullopt;
    polled = true;
    pollfd p{fd_, POLLIN, 0};
    if (poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
    char chunk[65536];
    const ssize_t got = ::recv(fd_, chunk, sizeof(chunk), 0);
    if (got <= 0) {
      closed_ = true;
      return std::nullopt;
    }
    buffer_.append(chunk, static_cast<size_t>(got));
  }
}

bool TestStream::waitClosed(std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (!closed_ && std::chrono::steady_clock::now() < end) {
    receive(std::chrono::duration_cast<std::chrono::milliseconds>(
        end - std::chrono::steady_clock::now()));
  }
  return closed_;
}

std::unique_ptr<TestListener> TestListener::listen() {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return nullptr;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof(addr);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 || ::listen(fd, 8) != 0 ||
      getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    ::close(fd);
    return nullptr;
  }
  return std::unique_ptr<TestListener>(new TestListener(fd, ntohs(addr.sin_port)));
}

TestListener::~TestListener() {
  if (fd_ >= 0) ::close(fd_);
}

std::unique_ptr<TestStream> TestListener::accept(std::chrono::milliseconds timeout) {
  pollfd p{fd_, POLLIN, 0};
  if (poll(&p, 1, static_cast<int>(timeout.count())) <= 0) return nullptr;
  const int fd = ::accept4(fd_, nullptr, nullptr, SOCK_CLOEXEC);
  if (fd < 0) return nullptr;
  return TestStream::adopt(fd);
}

v1::StreamMessage helloMessage(v1::Hello::Role role, uint32_t id, uint64_t fingerprint,
                               uint32_t version) {
  v1::StreamMessage m;
  m.mutable_hello()->set_role(role);
  m.mutable_hello()->set_id(id);
  m.mutable_hello()->set_wall_fingerprint(fingerprint);
  m.mutable_hello()->set_version(version);
  const auto nonce = auth::randomNonce();
  m.mutable_hello()->set_nonce(
      std::string(reinterpret_cast<const char*>(nonce.data()), nonce.size()));
  return m;
}

HandshakeRecord shakeHands(TestStream& stream, const auth::StreamKey& key, uint64_t fingerprint,
                           auth::Party self, auth::Party server, uint64_t last_frame,
                           std::chrono::milliseconds timeout) {
  HandshakeRecord record;
  auth::ClientHandshake handshake(key, self, fingerprint, server);
  record.hello = handshake.hello(last_frame);
  if (!stream.send(record.hello)) {
    record.error = "could not send the Hello";
    return record;
  }
  record.answer = stream.receive(timeout);
  if (!record.answer) {
    record.error = stream.closed() ? "the stream closed instead of a Challenge" : "no Challenge";
    return record;
  }
  if (record.answer->has_refused()) {
    record.error = "refused: " + record.answer->refused().reason();
    return record;
  }
  if (!record.answer->has_challenge()) {
    record.error = "the answer to Hello is no Challenge: " + record.answer->ShortDebugString();
    return record;
  }
  v1::StreamMessage proof;
  if (auto refusal = handshake.onChallenge(record.answer->challenge(), *proof.mutable_proof())) {
    stream.send(auth::refusedMessage(refusal->message));
    record.error = refusal->label + ": " + refusal->message;
    return record;
  }
  record.proof = proof;
  if (!stream.send(proof)) record.error = "could not send the Proof";
  return record;
}

std::unique_ptr<TestStream> connectProven(uint16_t port, const auth::StreamKey& key,
                                          uint64_t fingerprint, auth::Party self,
                                          auth::Party server, uint64_t last_frame) {
  auto stream = TestStream::connect(port);
  if (!stream) {
    fmt::print(stderr, "{}: cannot connect to port {}\n", auth::partyName(self), port);
    return nullptr;
  }
  const HandshakeRecord record = shakeHands(*stream, key, fingerprint, self, server, last_frame);
  if (!record.ok()) {
    fmt::print(stderr, "{} -> {} on port {}: {}\n", auth::partyName(self), auth::partyName(server),
               port, record.error);
    return nullptr;
  }
  return stream;
}

uint32_t syntheticColour(uint32_t renderer, int i, int j) {
  return pixels::packRgba(static_cast<uint8_t>(40 + 70 * renderer), static_cast<uint8_t>(i * 3),
                          static_cast<uint8_t>(j * 5));
}

pixels::ViewportImage syntheticImage(uint32_t renderer, int w, int h, uint32_t depth, bool holes) {
  pixels::ViewportImage img(w, h);
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      if (holes && (i + 2 * j) % 7 == 0) continue;  // vacant: depth stays kFarDepth
      img.set(i, j, syntheticColour(renderer, i, j), depth);
    }
  }
  return img;
}

// ---------------------------------------------------------------------------------------------

FakeRenderer::FakeRenderer(const v1::WallFile& wall, std::vector<uint16_t> ports,
                           std::vector<std::vector<wall::Rect>> compositor_tiles, Options options)
    : wall_(wall),
      ports_(std::move(ports)),
      tiles_(std::move(compositor_tiles)),
      options_(std::move(options)),
      image_(syntheticImage(
          options_.id, options_.width > 0 ? options_.width : static_cast<int>(wall.tile_width_px()),
          options_.height > 0 ? options_.height : static_cast<int>(wall.tile_height_px()),
          options_.depth, options_.holes)) {
  connectAll();
  thread_ = std::thread([this] { run(); });
}

FakeRenderer::~FakeRenderer() {
  stop();
}

void FakeRenderer::stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  streams_.clear();
  connected_ = false;
}

bool FakeRenderer::connectAll() {
  if (!options_.key) {
    fmt::print(stderr, "FakeRenderer {}: no stream key in its options\n", options_.id);
    return false;
  }
  const uint64_t fp = wall::wallFingerprint(wall_);
  for (size_t k = 0; k < ports_.size(); ++k) {
    auto s = connectProven(ports_[k], *options_.key, fp, {v1::Hello::RENDERER, options_.id},
                           {v1::Hello::COMPOSITOR, static_cast<uint32_t>(k)});
    if (!s) return false;
    streams_.push_back(std::move(s));
  }
  connected_ = true;
  return true;
}

std::vector<uint64_t> FakeRenderer::grants() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return grants_;
}

std::map<uint64_t, uint64_t> FakeRenderer::deadlines() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return deadlines_;
}

void FakeRenderer::sendFrame(uint64_t frame) {
  for (size_t k = 0; k < streams_.size(); ++k) {
    v1::StreamMessage m;
    auto* f = m.mutable_fragment();
    encoder_.encode(image_, options_.placement, tiles_[k], *f);
    f->set_frame(frame);
    f->set_renderer_id(options_.id);
    f->set_level(options_.level);
    f->set_render_us(1000 + options_.id);
    f->set_cpu_us(2000 + options_.id);
    f->set_triangles_drawn(10 * (options_.id + 1));
    f->set_gaze_x_px(options_.gaze_x_px);
    f->set_gaze_y_px(options_.gaze_y_px);
    if (options_.gaze_age) {
      const auto now = std::chrono::duration_cast<std::chrono::microseconds>(
          std::chrono::system_clock::now().time_since_epoch());
      f->set_gaze_arrival_time_us(static_cast<uint64_t>((now - *options_.gaze_age).count()));
    }
    if (streams_[k] && streams_[k]->send(m)) continue;
    // The compositor went away: try it again (a restarted one listens on the same port), as a
    // real renderer's Reconnector would. This frame's fragment for it is lost.
    streams_[k] = connectProven(ports_[k], *options_.key, wall::wallFingerprint(wall_),
                                {v1::Hello::RENDERER, options_.id},
                                {v1::Hello::COMPOSITOR, static_cast<uint32_t>(k)});
  }
}

void FakeRenderer::run() {
  if (!connected_) return;
  while (!stop_) {
    if (!streams_[0]) {  // the master is gone and could not be reached again
      connected_ = false;
      return;
    }
    auto m = streams_[0]->receive(20ms);
    if (!m) {
      if (streams_[0]->closed()) {
        connected_ = false;
        return;
      }
      continue;
    }
    if (!m->has_grant()) continue;
    const uint64_t frame = m->grant().frame();
    {
      std::lock_guard<std::mutex> lock(mutex_);
      grants_.push_back(frame);
      deadlines_[frame] = m->grant().deadline_us();
    }
    if (options_.late_frames) {
      for (uint64_t late : options_.late_frames(frame)) sendFrame(late);
    }
    if (!options_.should_send || options_.should_send(frame)) sendFrame(frame);
    if (options_.frame_pause.count() > 0) std::this_thread::sleep_for(options_.frame_pause);
  }
}

// ---------------------------------------------------------------------------------------------

std::string fetchMetrics(uint16_t port) {
  std::string all;
  const int sock = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(sock, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    ::close(sock);
    return {};
  }
  const std::string req = "GET /metrics HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n";
  if (::send(sock, req.data(), req.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(req.size())) {
    ::close(sock);
    return {};
  }
  timeval tv{2, 0};
  setsockopt(sock, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  char chunk[8192];
  ssize_t n;
  while ((n = ::recv(sock, chunk, sizeof(chunk), 0)) > 0) all.append(chunk, static_cast<size_t>(n));
  ::close(sock);
  const size_t body = all.find("\r\n\r\n");
  return body == std::string::npos ? std::string() : all.substr(body + 4);
}

double metricValue(const std::string& text, const std::string& sample) {
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.starts_with(sample + " ")) return std::stod(line.substr(sample.size() + 1));
  }
  return 0;
}

std::vector<std::string> readLines(const fs::path& path) {
  std::vector<std::string> lines;
  std::ifstream in(path);
  std::string line;
  // A daemon may be writing its next line as the test reads: a last line without its newline is
  // not written yet, and is left for the next read.
  while (std::getline(in, line)) {
    if (in.eof()) break;
    if (!line.empty()) lines.push_back(line);
  }
  return lines;
}

bool waitForLines(const fs::path& path, size_t n, std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    if (readLines(path).size() >= n) return true;
    std::this_thread::sleep_for(10ms);
  }
  return readLines(path).size() >= n;
}

std::string compositordPath() {
  return std::string(METAWALL_BIN_DIR) + "/metawall-compositord";
}

}  // namespace metawall::testing
