// Test harness for metawall-compositord as real processes on 127.0.0.1: a daemon started in the
// background (always killed at the end), a wall file and a stream key written for the test, a
// raw framed stream that can wait for a message without giving up the stream, the stream
// handshake spoken on it by libs/auth's ClientHandshake (the daemons' own code), and a fake
// renderer that proves itself to every compositor and answers grants with real fragments
// (pixels::FragmentEncoder) from a synthetic viewport image.
#pragma once

#include <sys/types.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "metawall/auth/handshake.h"
#include "metawall/auth/stream_key.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/pixels/image.h"
#include "metawall/v1/stream.pb.h"
#include "metawall/v1/wall.pb.h"
#include "metawall/wall/geometry.h"
#include "temp_dir.h"

namespace metawall::testing {

// One program running in the background, its stdout and stderr going to `log`. The destructor
// kills it (SIGKILL) if it still runs, so no test leaves a process behind.
class DaemonProcess {
 public:
  DaemonProcess(std::vector<std::string> argv, std::filesystem::path log,
                std::vector<std::string> env = {});
  ~DaemonProcess();
  DaemonProcess(const DaemonProcess&) = delete;
  DaemonProcess& operator=(const DaemonProcess&) = delete;

  // Waits until it exits; its exit code, -1 when killed by a signal, nullopt on timeout.
  std::optional<int> wait(std::chrono::milliseconds timeout);
  // Sends `signo`, then waits as above.
  std::optional<int> stop(int signo, std::chrono::milliseconds timeout);
  bool running();
  std::string log() const;  // what it wrote so far
  // The process (for vmRssKb and /proc); a program started through prlimit(1) keeps it, as
  // prlimit execs the program.
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
  int status_ = 0;
  bool exited_ = false;
  std::filesystem::path log_;
};

// Waits for a compositord --port-file and returns its "listen" and "metrics" ports.
struct Ports {
  uint16_t listen = 0;
  uint16_t metrics = 0;
};
std::optional<Ports> waitForPortFile(const std::filesystem::path& path,
                                     std::chrono::milliseconds timeout);

// A test wall: `columns × rows` tiles of `tile_w × tile_h`, the given level scales, `renderers`
// renderers and compositors given as lists of tiles (column, row).
struct TestWallSpec {
  int columns = 3, rows = 3;
  int tile_w = 64, tile_h = 48;
  std::vector<int> scales = {1, 2, 3};
  int renderers = 3;
  std::vector<std::vector<std::pair<int, int>>> compositors;  // empty: one owning every tile
  uint32_t frames_in_flight = 2;
  uint32_t deadline_ms = 500;
  uint32_t background_rgb = 0x102030;
};
std::string testWallText(const TestWallSpec& spec);
// Writes the text to dir/wall.textproto and returns the parsed, validated wall and the path.
v1::WallFile writeTestWall(const TestWallSpec& spec, const std::filesystem::path& dir,
                           std::filesystem::path* path);

// A fresh stream key written to `path` (auth::writeNewStreamKey, mode 0600), for a daemon's
// --stream-key and for the test's own peers. nullptr when it cannot be written (why goes to
// stderr).
std::shared_ptr<const auth::StreamKey> writeTestStreamKey(const std::filesystem::path& path);

// A framed stream over a blocking TCP socket with its own receive buffer: receive() with a
// timeout leaves the stream usable.
class TestStream {
 public:
  static std::unique_ptr<TestStream> connect(uint16_t port);
  // Takes over a connected socket (TestListener's accept).
  static std::unique_ptr<TestStream> adopt(int fd);
  ~TestStream();
  bool send(const v1::StreamMessage& message);
  bool sendRaw(const std::string& bytes);
  // One send that does not wait: how many of `bytes` the socket took (0 when its buffer is
  // full), or -1 once the peer has closed or reset the stream.
  ssize_t sendSome(std::string_view bytes);
  // One message within `timeout`; nullopt on timeout, end of stream or a bad frame (see closed()).
  // The socket is read at least once, so a zero timeout still takes what has arrived.
  std::optional<v1::StreamMessage> receive(std::chrono::milliseconds timeout);
  // True once the peer closed the stream (read returned 0 or an error).
  bool closed() const { return closed_; }
  // Waits up to `timeout` for the peer to close the stream, discarding messages.
  bool waitClosed(std::chrono::milliseconds timeout);
  void close();

 private:
  explicit TestStream(int fd) : fd_(fd) {}
  int fd_ = -1;
  bool closed_ = false;
  std::string buffer_;
};

// A TCP listener on 127.0.0.1 with a kernel-picked port, for a test that plays a daemon's
// accepting side (a fake master).
class TestListener {
 public:
  static std::unique_ptr<TestListener> listen();
  ~TestListener();
  uint16_t port() const { return port_; }
  // The next connection within `timeout`, or nullptr.
  std::unique_ptr<TestStream> accept(std::chrono::milliseconds timeout);

 private:
  TestListener(int fd, uint16_t port) : fd_(fd), port_(port) {}
  int fd_ = -1;
  uint16_t port_ = 0;
};

// A Hello made by hand, not by a ClientHandshake: what a process that has the wall's fingerprint
// but not its key can say. It carries a fresh 32-byte nonce, so a compositor answers it with a
// Challenge when `version` is this build's.
v1::StreamMessage helloMessage(v1::Hello::Role role, uint32_t id, uint64_t fingerprint,
                               uint32_t version = auth::kStreamProtocolVersion);

// One stream handshake as the connecting side (auth::ClientHandshake), and what was said.
struct HandshakeRecord {
  v1::StreamMessage hello;                  // this side's Hello
  std::optional<v1::StreamMessage> answer;  // the server's first answer, if one came
  std::optional<v1::StreamMessage> proof;   // this side's Proof, when the Challenge was good
  std::string error;                        // why the handshake did not complete; empty if it did
  bool ok() const { return error.empty(); }
};
// Says Hello on `stream` as `self` (with `key` and the wall's `fingerprint`) to `server`, waits up
// to `timeout` for its Challenge and answers Proof. A Challenge that fails (another key, another
// party) is answered with Refused, as a daemon does; a Refused from the server ends it too.
HandshakeRecord shakeHands(TestStream& stream, const auth::StreamKey& key, uint64_t fingerprint,
                           auth::Party self, auth::Party server, uint64_t last_frame = 0,
                           std::chrono::milliseconds timeout = std::chrono::seconds(5));
// Connects to `port` and completes the handshake as above: the stream, ready for Fragments (a
// renderer) or SwapReadys (a compositor), or nullptr (why goes to stderr).
std::unique_ptr<TestStream> connectProven(uint16_t port, const auth::StreamKey& key,
                                          uint64_t fingerprint, auth::Party self,
                                          auth::Party server = {v1::Hello::COMPOSITOR, 0},
                                          uint64_t last_frame = 0);

// The synthetic picture of renderer `id`: a colour that depends on the renderer and the pixel
// (so that replication and placement show), depth `depth`, and pixels with (i + 2j) % 7 == 0
// vacant when `holes`.
uint32_t syntheticColour(uint32_t renderer, int i, int j);
pixels::ViewportImage syntheticImage(uint32_t renderer, int w, int h, uint32_t depth, bool holes);

// A renderer on its own thread: connects to every compositor (ports[k] is compositor k's, the
// master's first), completes the handshake with each (connectProven with options.key), and
// answers each Grant from the master with one fragment per compositor, encoded from
// syntheticImage at `placement`. `should_send(frame)` may withhold a frame (a missing or late
// renderer). A stream whose send fails is reconnected (with the handshake) at the next frame.
// Stops (closing its streams) on stop() or destruction, or when the master closes its stream
// (connected() turns false).
class FakeRenderer {
 public:
  struct Options {
    // The wall's stream key (writeTestStreamKey); required.
    std::shared_ptr<const auth::StreamKey> key;
    uint32_t id = 0;
    uint32_t level = 0;
    pixels::ViewportPlacement placement;
    uint32_t depth = 100;
    bool holes = false;
    std::function<bool(uint64_t frame)> should_send;  // empty: every frame
    // On the grant of `frame`, first sends these (older) frames' fragments: late fragments.
    std::function<std::vector<uint64_t>(uint64_t frame)> late_frames;
    // Pause after each frame, to keep a long-running test's frame rate (and its files) small.
    std::chrono::milliseconds frame_pause{0};
    // The viewport's pixels; 0: one tile's (a foveated renderer). A fullres renderer draws the
    // whole wall.
    int width = 0, height = 0;
    // Fragment fields 15-17, as a renderer copies them from its snapshot: the gaze in wall
    // pixels and `gaze_age` before the fragment is sent as the packet's arrival at stated
    // (no arrival time when nullopt).
    float gaze_x_px = 0, gaze_y_px = 0;
    std::optional<std::chrono::microseconds> gaze_age;
  };
  // `compositor_tiles[k]`: the tiles (wall pixels) of the compositor listening on ports[k].
  FakeRenderer(const v1::WallFile& wall, std::vector<uint16_t> ports,
               std::vector<std::vector<wall::Rect>> compositor_tiles, Options options);
  ~FakeRenderer();
  void stop();
  std::vector<uint64_t> grants() const;            // grant frames received, in order
  std::map<uint64_t, uint64_t> deadlines() const;  // grant frame → deadline_us
  bool connected() const { return connected_; }

 private:
  void run();
  bool connectAll();
  void sendFrame(uint64_t frame);

  v1::WallFile wall_;
  std::vector<uint16_t> ports_;
  std::vector<std::vector<wall::Rect>> tiles_;
  Options options_;
  pixels::ViewportImage image_;
  pixels::FragmentEncoder encoder_;
  std::vector<std::unique_ptr<TestStream>> streams_;
  mutable std::mutex mutex_;
  std::vector<uint64_t> grants_;
  std::map<uint64_t, uint64_t> deadlines_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> connected_{false};
  std::thread thread_;
};

// GET /metrics from 127.0.0.1:port; the body, or empty on failure.
std::string fetchMetrics(uint16_t port);
// The value of one sample line of the text format, e.g.
// metricValue(text, "metawall_streams_closed_total{reason=\"framing\"}"); 0 if absent.
double metricValue(const std::string& text, const std::string& sample);

// The complete lines of a text file, empty lines left out (a last line without its newline is
// still being written and is left out too; none when the file does not exist).
std::vector<std::string> readLines(const std::filesystem::path& path);
// Polls until `path` has at least `n` lines or the timeout passes.
bool waitForLines(const std::filesystem::path& path, size_t n, std::chrono::milliseconds timeout);

std::string compositordPath();

}  // namespace metawall::testing
