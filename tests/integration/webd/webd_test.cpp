// metawall-webd as a real process on 127.0.0.1, between phones played by WebSocket clients
// (ws_client.h, libwebsockets' client API) and a real metawall-stated with the wall's stream key
// and device keys: the page served, pairing and its refusals, gaze reaching stated, malformed and
// over-rate messages, eight phones at once, the thumbnail, and metawall-ctl pair's URL.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <csignal>
#include <fstream>
#include <functional>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "compositord_harness.h"
#include "loopback_socket.h"
#include "metawall/auth/stream_key.h"
#include "metawall/daemon/port_file.h"
#include "metawall/state/query_client.h"
#include "metawall/wall/wall_file.h"
#include "metawall/web/pairing.h"
#include "run_program.h"
#include "temp_dir.h"
#include "ws_client.h"

namespace metawall::testing {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;

const std::string kKeyHex = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";
constexpr uint32_t kFirst = 100;
constexpr uint32_t kPhones = 8;

int64_t unixNow() {
  return std::chrono::duration_cast<std::chrono::seconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

template <class F>
bool waitFor(F condition, std::chrono::milliseconds timeout = 8s,
             std::chrono::milliseconds step = 5ms) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    if (condition()) return true;
    std::this_thread::sleep_for(step);
  }
  return condition();
}

uint16_t portOf(const std::string& address) {
  return static_cast<uint16_t>(std::stoi(address.substr(address.rfind(':') + 1)));
}

// One HTTP/1.1 GET; the status code and the body.
std::pair<int, std::string> httpGet(uint16_t port, const std::string& path) {
  const int fd = connectLoopback(port);
  if (fd < 0) return {0, ""};
  const std::string request =
      fmt::format("GET {} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n", path);
  (void)!::write(fd, request.data(), request.size());
  std::string response;
  char buffer[8192];
  ssize_t n;
  while ((n = ::read(fd, buffer, sizeof(buffer))) > 0)
    response.append(buffer, static_cast<size_t>(n));
  ::close(fd);
  if (response.size() < 12) return {0, response};
  const int status = std::atoi(response.substr(9, 3).c_str());
  const auto body_at = response.find("\r\n\r\n");
  std::string body = body_at == std::string::npos ? "" : response.substr(body_at + 4);
  return {status, body};
}

// Rows of /proc/net/snmp's Udp line: the kernel's count of datagrams it dropped for a full
// receive buffer (the loss on loopback, which is not webd's or stated's).
uint64_t udpReceiveBufferErrors() {
  std::ifstream in("/proc/net/snmp");
  std::string line, header;
  while (std::getline(in, line)) {
    if (!line.starts_with("Udp:")) continue;
    if (header.empty()) {
      header = line;
      continue;
    }
    std::istringstream names(header), values(line);
    std::string name, value;
    while (names >> name && values >> value) {
      if (name == "RcvbufErrors") return std::stoull(value);
    }
  }
  return 0;
}

// A real stated with the wall's stream key (queries must prove it) and keys for devices
// 100..107 (signed packets only), on kernel-picked loopback ports.
class Stack {
 public:
  explicit Stack(TempDir& dir) : dir_(dir) {
    wall_text_ = testWallText(TestWallSpec{});
    wall_text_ += "web { listen: \"127.0.0.1:0\" }\n";
    wall_path_ = writeFile(dir.file("wall.textproto"),
                           wall_text_ +
                               "stated { udp: \"127.0.0.1:0\" query: \"tcp:127.0.0.1:0\" http: "
                               "\"127.0.0.1:0\" stale_after_ms: 2000 }\n");
    std::string keys;
    for (uint32_t d = kFirst; d < kFirst + kPhones; ++d) keys += fmt::format("{} {}\n", d, kKeyHex);
    keys_path_ = writeFile(dir.file("keys.txt"), keys);
    key_path_ = dir.file("stream.key");
    key_ = writeTestStreamKey(key_path_);
    auto wall = wall::loadWallFile(wall_path_);
    if (wall) fingerprint_ = wall::wallFingerprint(*wall);
    stated_ = std::make_unique<DaemonProcess>(
        std::vector<std::string>{binPath("metawall-stated"), "--wall", wall_path_, "--keys",
                                 keys_path_, "--stream-key", key_path_, "--port-file",
                                 dir.file("stated.ports")},
        dir.path() / "stated.log");
    const auto ports = waitForPortFile(dir.file("stated.ports"), {"udp", "query"}, 20s);
    if (ports) {
      udp_ = *ports->get("udp");
      query_ = *ports->get("query");
    }
  }

  // webd with the common flags and `extra`; false when it did not come up.
  bool startWebd(std::vector<std::string> extra = {}) {
    std::vector<std::string> argv = {binPath("metawall-webd"),
                                     "--wall",
                                     wall_path_,
                                     "--udp",
                                     udp_,
                                     "--query",
                                     query_,
                                     "--stream-key",
                                     key_path_,
                                     "--keys",
                                     keys_path_,
                                     "--listen",
                                     "127.0.0.1:0",
                                     "--metrics",
                                     "127.0.0.1:0",
                                     "--port-file",
                                     dir_.file("webd.ports")};
    argv.insert(argv.end(), extra.begin(), extra.end());
    webd_ = std::make_unique<DaemonProcess>(argv, dir_.path() / "webd.log");
    const auto ports = waitForPortFile(dir_.file("webd.ports"), {"listen", "metrics"}, 10s);
    if (!ports) return false;
    listen_ = portOf(*ports->get("listen"));
    metrics_ = portOf(*ports->get("metrics"));
    return true;
  }

  bool ready() const { return !udp_.empty() && key_ != nullptr; }
  uint16_t port() const { return listen_; }
  const auth::StreamKey& key() const { return *key_; }
  DaemonProcess& webd() { return *webd_; }
  std::string logs() const {
    return "stated:\n" + stated_->log() + "\nwebd:\n" + (webd_ ? webd_->log() : "");
  }
  const std::string& wallPath() const { return wall_path_; }
  const std::string& keyPath() const { return key_path_; }
  const std::string& query() const { return query_; }
  const std::string& wallText() const { return wall_text_; }

  std::optional<state::QueryClient> client() {
    auto c = state::QueryClient::connect(
        query_, 2000, state::QueryAuth{key_.get(), {v1::Hello::TOOL, 0}, fingerprint_});
    if (!c) return std::nullopt;
    return std::move(*c);
  }
  std::optional<v1::DeviceState> device(state::QueryClient& c, uint32_t id) {
    auto snapshot = c.current();
    if (!snapshot) return std::nullopt;
    for (const auto& d : snapshot->devices()) {
      if (d.device_id() == id) return d;
    }
    return std::nullopt;
  }
  // One sample of webd's /metrics; -1 when absent.
  double metric(const std::string& sample) {
    const std::string text = "\n" + fetchMetrics(metrics_);
    const std::string line = "\n" + sample + " ";
    const auto at = text.find(line);
    return at == std::string::npos ? -1 : std::stod(text.substr(at + line.size()));
  }
  double labelled(const std::string& name, const std::string& reason) {
    return metric(fmt::format("{}{{reason=\"{}\"}}", name, reason));
  }

 private:
  TempDir& dir_;
  std::string wall_text_, wall_path_, keys_path_, key_path_, udp_, query_;
  std::shared_ptr<const auth::StreamKey> key_;
  uint64_t fingerprint_ = 0;
  std::unique_ptr<DaemonProcess> stated_, webd_;
  uint16_t listen_ = 0, metrics_ = 0;
};

std::string hello(const std::string& token) {
  return json{{"type", "hello"}, {"token", token}}.dump();
}
std::string gaze(double x, double y, uint64_t id) {
  return json{{"type", "gaze"}, {"x", x}, {"y", y}, {"id", id}}.dump();
}

// A phone paired as `device`: connected, hello sent, welcome received.
std::unique_ptr<WsClient> pairedPhone(Stack& stack, uint32_t device) {
  auto phone = std::make_unique<WsClient>(stack.port());
  if (!phone->waitConnected()) return nullptr;
  phone->send(hello(web::makePairingToken(stack.key(), device, unixNow() + 3600)));
  if (!phone->waitText("\"welcome\"", 5s)) return nullptr;
  return phone;
}

class WebdTest : public ::testing::Test {
 protected:
  void SetUp() override {
    stack_ = std::make_unique<Stack>(dir_);
    ASSERT_TRUE(stack_->ready()) << stack_->logs();
  }
  TempDir dir_;
  std::unique_ptr<Stack> stack_;
};

TEST_F(WebdTest, ServesThePageItsScriptAndStyleAndNothingElse) {
  ASSERT_TRUE(stack_->startWebd()) << stack_->logs();
  const auto [page_status, page] = httpGet(stack_->port(), "/");
  EXPECT_EQ(page_status, 200);
  EXPECT_NE(page.find("id=\"wall\""), std::string::npos);
  EXPECT_NE(page.find("id=\"handle-x\""), std::string::npos);
  EXPECT_NE(page.find("id=\"zoom\""), std::string::npos);
  EXPECT_NE(page.find("id=\"status\""), std::string::npos);
  const auto [js_status, js] = httpGet(stack_->port(), "/app.js");
  EXPECT_EQ(js_status, 200);
  EXPECT_NE(js.find("metawallPage"), std::string::npos);
  EXPECT_EQ(httpGet(stack_->port(), "/style.css").first, 200);
  EXPECT_EQ(httpGet(stack_->port(), "/secret").first, 404);
  EXPECT_EQ(httpGet(stack_->port(), "/../etc/passwd").first, 404);
  // A WebSocket on another path, or without the subprotocol, is refused.
  WsClient wrong_path(stack_->port(), "/other");
  EXPECT_FALSE(wrong_path.waitConnected());
  WsClient no_protocol(stack_->port(), "/ws", "");
  EXPECT_FALSE(no_protocol.waitConnected());
}

TEST_F(WebdTest, PairedPhonesGazeReachesStatedWithin100Ms) {
  ASSERT_TRUE(stack_->startWebd()) << stack_->logs();
  auto phone = std::make_unique<WsClient>(stack_->port());
  ASSERT_TRUE(phone->waitConnected()) << stack_->logs();
  phone->send(hello(web::makePairingToken(stack_->key(), 103, unixNow() + 60)));
  const auto welcome = phone->waitText("\"welcome\"", 5s);
  ASSERT_TRUE(welcome) << stack_->logs();
  const json w = json::parse(*welcome);
  EXPECT_EQ(w["device"], 103);
  EXPECT_EQ(w["wall"]["columns"], 3);
  EXPECT_EQ(w["wall"]["rows"], 3);
  EXPECT_EQ(w["wall"]["tile_width_px"], 64);
  EXPECT_EQ(w["wall"]["tile_height_px"], 48);
  EXPECT_EQ(w["wall"]["bezel_x_px"], 0);
  auto client = stack_->client();
  ASSERT_TRUE(client);
  for (int i = 0; i < 5; ++i) {
    const double x = 0.1 + 0.15 * i, y = 0.9 - 0.1 * i;
    const auto sent = std::chrono::steady_clock::now();
    phone->send(gaze(x, y, static_cast<uint64_t>(i + 1)));
    const bool arrived = waitFor(
        [&] {
          const auto d = stack_->device(*client, 103);
          return d && std::abs(d->packet().gaze_x() - x) < 1e-4 &&
                 std::abs(d->packet().gaze_y() - y) < 1e-4;
        },
        2s, 1ms);
    const auto took = std::chrono::steady_clock::now() - sent;
    ASSERT_TRUE(arrived) << stack_->logs();
    EXPECT_LT(took, 100ms) << "gaze " << i;
  }
  // The page hears back its own device's gaze as stated has it.
  EXPECT_TRUE(waitFor([&] {
    for (const auto& text : phone->texts()) {
      const json m = json::parse(text);
      if (m["type"] == "state" && m["device_gaze"].is_array() &&
          std::abs(m["device_gaze"][0].get<double>() - 0.7) < 1e-4 &&
          std::abs(m["device_gaze"][1].get<double>() - 0.5) < 1e-4) {
        // Without roles the lowest live device drives the wall's gaze: this one.
        return m["gaze"] == m["device_gaze"] && m["frame"].is_number();
      }
    }
    return false;
  })) << stack_->logs();
  // Its packets are signed with device 103's key, and stated counts no drop.
  auto stats = client->stats();
  ASSERT_TRUE(stats);
  for (const auto& [reason, n] : stats->dropped()) EXPECT_EQ(n, 0u) << reason;
  // A ping is answered.
  phone->send(R"({"type":"ping","id":77})");
  EXPECT_TRUE(phone->waitText("\"pong\"", 3s));
  EXPECT_EQ(stack_->metric("metawall_webd_phones_connected"), 1);
  // Re-sent while the socket is open: stated keeps the device live past its 2 s stale timeout.
  std::this_thread::sleep_for(2500ms);
  const auto d = stack_->device(*client, 103);
  ASSERT_TRUE(d);
  EXPECT_FALSE(d->stale());
  // metawall-ctl state lists the phone's device by its id.
  const auto state = runProgram({binPath("metawall-ctl"), "--stated", stack_->query(), "--wall",
                                 stack_->wallPath(), "--stream-key", stack_->keyPath(), "state"},
                                30);
  EXPECT_EQ(state.exit_code, 0) << state.err;
  EXPECT_NE(state.out.find("\"device_id\": 103"), std::string::npos) << state.out;
}

TEST_F(WebdTest, RefusesWrongExpiredAndForeignTokensAndMessagesBeforeHello) {
  ASSERT_TRUE(stack_->startWebd()) << stack_->logs();
  const auto other = auth::StreamKey(std::vector<uint8_t>(32, 7));
  struct Case {
    std::string first_message;
    std::string reason_part;
    std::string metric;
  };
  const std::vector<Case> cases = {
      {hello(web::makePairingToken(other, 100, unixNow() + 60)), "bad token: bad signature",
       "bad_signature"},
      {hello(web::makePairingToken(stack_->key(), 100, unixNow() - 1)), "bad token: expired at",
       "expired"},
      {hello(web::makePairingToken(stack_->key(), 5, unixNow() + 60)),
       "bad token: device 5 is not a web handheld device (100..107)", "not_web_device"},
      {hello("not-a-token"), "bad token: malformed token", "malformed_token"},
      {gaze(0.5, 0.5, 1), "pair first", "no_hello"},
  };
  for (const auto& c : cases) {
    WsClient phone(stack_->port());
    ASSERT_TRUE(phone.waitConnected());
    phone.send(c.first_message);
    const auto code = phone.waitClosed(5s);
    ASSERT_TRUE(code) << c.metric;
    EXPECT_EQ(*code, 4001) << c.metric;
    EXPECT_NE(phone.closeReason().find(c.reason_part), std::string::npos) << phone.closeReason();
    EXPECT_TRUE(phone.texts().empty());
  }
  EXPECT_TRUE(waitFor(
      [&] { return stack_->labelled("metawall_webd_pairings_refused_total", "no_hello") == 1; }));
  for (const auto& c : cases) {
    EXPECT_EQ(stack_->labelled("metawall_webd_pairings_refused_total", c.metric), 1) << c.metric;
  }
  EXPECT_EQ(stack_->labelled("metawall_webd_sockets_closed_total", "bad_token"), 5);
  EXPECT_EQ(stack_->metric("metawall_webd_phones_connected"), 0);
  EXPECT_TRUE(stack_->webd().running());
}

TEST_F(WebdTest, MalformedMessageClosesOnlyItsSocket) {
  ASSERT_TRUE(stack_->startWebd()) << stack_->logs();
  auto a = pairedPhone(*stack_, 100);
  auto b = pairedPhone(*stack_, 101);
  ASSERT_TRUE(a && b) << stack_->logs();
  a->send(R"({"type":"gaze","x":2,"y":0.5,"id":1})");
  const auto code = a->waitClosed(5s);
  ASSERT_TRUE(code);
  EXPECT_EQ(*code, 1007);
  EXPECT_NE(a->closeReason().find("gaze.x"), std::string::npos) << a->closeReason();
  // The other phone goes on.
  auto client = stack_->client();
  ASSERT_TRUE(client);
  b->send(gaze(0.25, 0.75, 1));
  EXPECT_TRUE(waitFor([&] {
    const auto d = stack_->device(*client, 101);
    return d && std::abs(d->packet().gaze_x() - 0.25) < 1e-4;
  })) << stack_->logs();
  EXPECT_FALSE(b->isClosed());
  // A second hello on a paired socket is out of turn.
  b->send(hello(web::makePairingToken(stack_->key(), 101, unixNow() + 60)));
  const auto b_code = b->waitClosed(5s);
  ASSERT_TRUE(b_code);
  EXPECT_EQ(*b_code, 1008);
  EXPECT_TRUE(waitFor(
      [&] { return stack_->labelled("metawall_webd_sockets_closed_total", "out_of_turn") == 1; }));
  EXPECT_EQ(stack_->labelled("metawall_webd_messages_dropped_total", "malformed"), 2);
  EXPECT_EQ(stack_->labelled("metawall_webd_sockets_closed_total", "malformed"), 1);
  EXPECT_TRUE(stack_->webd().running());
}

TEST_F(WebdTest, SameTokenOnASecondSocketTakesTheDeviceOver) {
  ASSERT_TRUE(stack_->startWebd()) << stack_->logs();
  auto first = pairedPhone(*stack_, 102);
  ASSERT_TRUE(first) << stack_->logs();
  auto second = pairedPhone(*stack_, 102);
  ASSERT_TRUE(second) << stack_->logs();
  const auto code = first->waitClosed(5s);
  ASSERT_TRUE(code);
  EXPECT_EQ(*code, 4002);
  EXPECT_EQ(first->closeReason(), "paired elsewhere");
  EXPECT_FALSE(second->isClosed());
  EXPECT_TRUE(waitFor([&] {
    return stack_->labelled("metawall_webd_sockets_closed_total", "paired_elsewhere") == 1;
  }));
  EXPECT_EQ(stack_->metric("metawall_webd_phones_connected"), 1);
}

TEST_F(WebdTest, OverRateMessagesAreDroppedAndCountedNotClosed) {
  ASSERT_TRUE(stack_->startWebd({"--rate-limit", "20", "--rate-burst", "10"})) << stack_->logs();
  auto phone = pairedPhone(*stack_, 100);
  ASSERT_TRUE(phone) << stack_->logs();
  for (int i = 1; i <= 200; ++i) phone->send(gaze(0.5, 0.001 * i, static_cast<uint64_t>(i)));
  EXPECT_TRUE(waitFor([&] {
    const double accepted = stack_->metric("metawall_webd_messages_accepted_total");
    const double dropped = stack_->labelled("metawall_webd_messages_dropped_total", "rate");
    return accepted + dropped == 201;  // the hello and 200 gazes
  })) << stack_->logs();
  EXPECT_GT(stack_->labelled("metawall_webd_messages_dropped_total", "rate"), 150);
  EXPECT_FALSE(phone->isClosed());
  std::this_thread::sleep_for(300ms);  // the bucket refills
  phone->send(R"({"type":"ping","id":5})");
  EXPECT_TRUE(phone->waitText("\"pong\"", 3s));
}

TEST_F(WebdTest, EightPhonesAtOnceEachLastUpdateReachesStatedWithoutLoss) {
  ASSERT_TRUE(stack_->startWebd({"--rate-limit", "100000", "--rate-burst", "100000"}))
      << stack_->logs();
  const uint64_t rcvbuf_errors_before = udpReceiveBufferErrors();
  std::vector<std::unique_ptr<WsClient>> phones;
  for (uint32_t d = kFirst; d < kFirst + kPhones; ++d) {
    phones.push_back(pairedPhone(*stack_, d));
    ASSERT_TRUE(phones.back()) << stack_->logs();
  }
  const auto value = [](uint32_t phone, int i) { return 0.001 * i + 0.05 * phone; };
  for (int i = 1; i <= 200; ++i) {
    for (uint32_t p = 0; p < kPhones; ++p) {
      phones[p]->send(gaze(value(p, i), 0.5, static_cast<uint64_t>(i)));
    }
    std::this_thread::sleep_for(1ms);
  }
  auto client = stack_->client();
  ASSERT_TRUE(client);
  for (uint32_t p = 0; p < kPhones; ++p) {
    EXPECT_TRUE(waitFor([&] {
      const auto d = stack_->device(*client, kFirst + p);
      return d && std::abs(d->packet().gaze_x() - value(p, 200)) < 1e-4;
    })) << "phone "
        << p << "\n"
        << stack_->logs();
  }
  // Closed sockets stop the re-sends; then what webd sent is what stated received.
  phones.clear();
  EXPECT_TRUE(waitFor([&] { return stack_->metric("metawall_webd_phones_connected") == 0; }));
  std::this_thread::sleep_for(200ms);
  const double sent = stack_->metric("metawall_webd_packets_sent_total");
  auto stats = client->stats();
  ASSERT_TRUE(stats);
  EXPECT_GE(sent, 8 * 200);
  EXPECT_EQ(stack_->labelled("metawall_webd_messages_dropped_total", "rate"), 0);
  const uint64_t lost = udpReceiveBufferErrors() - rcvbuf_errors_before;
  EXPECT_LE(stats->packets_received(), static_cast<uint64_t>(sent));
  EXPECT_GE(stats->packets_received() + lost, static_cast<uint64_t>(sent));
  EXPECT_EQ(stats->packets_accepted(), stats->packets_received());
  for (const auto& [reason, n] : stats->dropped()) EXPECT_EQ(n, 0u) << reason;
}

TEST_F(WebdTest, ThumbnailChangesArePushedAsBinaryMessages) {
  const std::string thumb = dir_.file("wall.png");
  const auto write = [&](const std::string& bytes) {
    writeFile(thumb + ".tmp", bytes);
    std::filesystem::rename(thumb + ".tmp", thumb);
  };
  write("\x89PNG first");
  ASSERT_TRUE(stack_->startWebd({"--thumbnail", thumb})) << stack_->logs();
  auto phone = pairedPhone(*stack_, 100);
  ASSERT_TRUE(phone) << stack_->logs();
  ASSERT_TRUE(phone->waitBinaries(1, 5s)) << stack_->logs();
  EXPECT_EQ(phone->binaries().back(), "\x89PNG first");
  std::this_thread::sleep_for(250ms);
  write("\x89PNG second, longer");
  ASSERT_TRUE(phone->waitBinaries(2, 5s)) << stack_->logs();
  EXPECT_EQ(phone->binaries().back(), "\x89PNG second, longer");
}

TEST_F(WebdTest, CtlPairPrintsAUrlWhoseTokenWebdAcceptsAndWritesAPng) {
  ASSERT_TRUE(stack_->startWebd()) << stack_->logs();
  // The wall as ctl reads it: stated's real query address (the fingerprint leaves addresses out).
  const std::string wall =
      writeFile(dir_.file("ctl-wall.textproto"),
                stack_->wallText() + fmt::format("stated {{ query: \"{}\" }}\n", stack_->query()));
  // Device 100 is live, so pair picks 101.
  auto live = pairedPhone(*stack_, 100);
  ASSERT_TRUE(live);
  live->send(gaze(0.5, 0.5, 1));
  auto client = stack_->client();
  ASSERT_TRUE(client);
  ASSERT_TRUE(waitFor([&] { return stack_->device(*client, 100).has_value(); }));
  const std::string png = dir_.file("pair.png");
  const auto r = runProgram({binPath("metawall-ctl"), "pair", "--wall", wall, "--stream-key",
                             stack_->keyPath(), "--valid", "30m", "--png", png, "--url",
                             fmt::format("http://127.0.0.1:{}/", stack_->port())},
                            30);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string prefix = fmt::format("handheld page: http://127.0.0.1:{}/#t=", stack_->port());
  const auto at = r.out.find(prefix);
  ASSERT_NE(at, std::string::npos) << r.out;
  const std::string token =
      r.out.substr(at + prefix.size(), r.out.find('\n', at) - at - prefix.size());
  EXPECT_EQ(token.size(), web::kPairingTokenChars);
  EXPECT_NE(r.out.find("\u2588"), std::string::npos);  // the QR code in half blocks
  std::ifstream in(png, std::ios::binary);
  std::string head(8, '\0');
  in.read(head.data(), 8);
  EXPECT_EQ(head, "\x89PNG\r\n\x1a\n");
  WsClient phone(stack_->port());
  ASSERT_TRUE(phone.waitConnected());
  phone.send(hello(token));
  const auto welcome = phone.waitText("\"welcome\"", 5s);
  ASSERT_TRUE(welcome) << phone.closeReason();
  EXPECT_EQ(json::parse(*welcome)["device"], 101);
  // stated unreachable: pair says so and pairs the first device.
  const std::string away =
      writeFile(dir_.file("away-wall.textproto"),
                stack_->wallText() + "stated { query: \"tcp:127.0.0.1:1\" }\n");
  const auto fallback = runProgram({binPath("metawall-ctl"), "pair", "--wall", away, "--stream-key",
                                    stack_->keyPath(), "--timeout-ms", "500"},
                                   30);
  EXPECT_EQ(fallback.exit_code, 0) << fallback.err;
  EXPECT_NE(fallback.err.find("cannot ask stated"), std::string::npos) << fallback.err;
  EXPECT_NE(fallback.out.find("device 100,"), std::string::npos) << fallback.out;
}

// Whatever comes in, webd goes on: garbage on the HTTP port, an oversized request line, binary,
// oversized and non-UTF-8 messages, sockets that never say hello; each closes its own socket.
TEST_F(WebdTest, HostileInputNeverStopsTheDaemon) {
  ASSERT_TRUE(stack_->startWebd()) << stack_->logs();
  for (const std::string& junk :
       {std::string("\x16\x03\x01\x02\x00garbage\r\n\r\n"),
        "GET /" + std::string(20000, 'a') + " HTTP/1.1\r\nHost: x\r\n\r\n",
        std::string("GET / HTTP/1.1\r\n") + std::string(100000, 'x'), std::string(3, '\0')}) {
    const int fd = connectLoopback(stack_->port());
    ASSERT_GE(fd, 0);
    (void)!::send(fd, junk.data(), junk.size(), MSG_NOSIGNAL);
    ::close(fd);
  }
  const auto expectClosed = [&](const std::function<void(WsClient&)>& act, int code) {
    auto phone = pairedPhone(*stack_, 104);
    ASSERT_TRUE(phone) << stack_->logs();
    act(*phone);
    const auto got = phone->waitClosed(5s);
    ASSERT_TRUE(got);
    EXPECT_EQ(*got, code) << phone->closeReason();
  };
  expectClosed([](WsClient& p) { p.sendBinary("\x89PNG"); }, 1007);
  expectClosed([](WsClient& p) { p.send(std::string(5000, ' ')); }, 1007);
  expectClosed([](WsClient& p) { p.send(R"({"type":"ping","id":1,"x":"\xff\xfe"})"); }, 1007);
  expectClosed([](WsClient& p) { p.send(R"({"type":"axes","axes":[[1e308,1e308],[0,1],[0,0]]})"); },
               1007);
  // A socket that never pairs is closed after 10 s.
  WsClient silent(stack_->port());
  ASSERT_TRUE(silent.waitConnected());
  const auto code = silent.waitClosed(15s);
  ASSERT_TRUE(code);
  EXPECT_EQ(*code, 4001);
  EXPECT_EQ(silent.closeReason(), "pair first: no hello within 10 s");
  EXPECT_TRUE(stack_->webd().running());
  EXPECT_EQ(httpGet(stack_->port(), "/").first, 200);
  auto phone = pairedPhone(*stack_, 105);
  EXPECT_TRUE(phone) << stack_->logs();
}

TEST_F(WebdTest, SigtermExitsCleanly) {
  ASSERT_TRUE(stack_->startWebd()) << stack_->logs();
  auto phone = pairedPhone(*stack_, 100);
  ASSERT_TRUE(phone);
  const auto code = stack_->webd().stop(SIGTERM, 10s);
  ASSERT_TRUE(code) << stack_->logs();
  EXPECT_EQ(*code, 0) << stack_->logs();
}

}  // namespace
}  // namespace metawall::testing
