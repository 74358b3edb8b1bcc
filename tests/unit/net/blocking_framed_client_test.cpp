#include <gtest/gtest.h>

#include <atomic>
#include <future>
#include <thread>

#include "metawall/net/framed_stream.h"
#include "metawall/v1/snapshot.pb.h"
#include "test_util.h"

namespace metawall::net {
namespace {

using namespace std::chrono_literals;

// A stated-like query server on its own loop thread: answers QueryRequest.snapshot_frame with a
// snapshot of that frame, and never answers `current` (to provoke timeouts).
class QueryServerThread {
 public:
  explicit QueryServerThread(const std::string& address) {
    std::promise<std::string> bound;
    auto ready = bound.get_future();
    thread_ = std::thread([this, address, bound = std::move(bound)]() mutable {
      std::vector<std::unique_ptr<FramedConnection>> connections;
      auto listener =
          FramedListener::listen(loop_, address, [&](std::unique_ptr<FramedConnection> c) {
            FramedConnection* raw = c.get();
            FramedCallbacks cbs;
            cbs.on_message = [raw](std::span<const std::byte> bytes) {
              v1::QueryRequest request;
              if (!request.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
                raw->close("bad request");
                return;
              }
              if (request.query_case() != v1::QueryRequest::kSnapshotFrame) return;  // silence
              v1::QueryResponse response;
              response.mutable_snapshot()->set_frame(request.snapshot_frame());
              raw->send(response);
            };
            raw->setCallbacks(std::move(cbs));
            connections.push_back(std::move(c));
          });
      if (!listener) {
        bound.set_value("");
        return;
      }
      bound.set_value((*listener)->localAddress());
      loop_.run();
    });
    address_ = ready.get();
  }
  ~QueryServerThread() {
    loop_.stopFromAnyThread();
    thread_.join();
  }
  const std::string& address() const { return address_; }

 private:
  EventLoop loop_;
  std::thread thread_;
  std::string address_;
};

TEST(BlockingFramedClient, CallGetsTheResponseFromAListenerInALoopThread) {
  QueryServerThread server("tcp:127.0.0.1:0");
  ASSERT_FALSE(server.address().empty());
  auto client = BlockingFramedClient::connect(server.address(), 1000ms);
  ASSERT_TRUE(client) << client.error().message();
  for (uint64_t frame = 1; frame <= 50; ++frame) {
    v1::QueryRequest request;
    request.set_snapshot_frame(frame);
    v1::QueryResponse response;
    auto s = client->call(request, response, 1000ms);
    ASSERT_TRUE(s) << s.error().message();
    EXPECT_EQ(response.snapshot().frame(), frame);
  }
}

TEST(BlockingFramedClient, WorksOverUnixSocket) {
  testing::TempDir dir;
  QueryServerThread server("unix:" + dir.file("q.sock"));
  ASSERT_EQ(server.address(), "unix:" + dir.file("q.sock"));
  auto client = BlockingFramedClient::connect(server.address(), 1000ms);
  ASSERT_TRUE(client) << client.error().message();
  v1::QueryRequest request;
  request.set_snapshot_frame(9);
  v1::QueryResponse response;
  ASSERT_TRUE(client->call(request, response, 1000ms));
  EXPECT_EQ(response.snapshot().frame(), 9u);
}

TEST(BlockingFramedClient, CallTimesOutWhenTheServerDoesNotAnswer) {
  QueryServerThread server("tcp:127.0.0.1:0");
  auto client = BlockingFramedClient::connect(server.address(), 1000ms);
  ASSERT_TRUE(client);
  v1::QueryRequest request;
  request.set_current(true);
  v1::QueryResponse response;
  const int64_t start = nowUs();
  auto s = client->call(request, response, 100ms);
  const int64_t took = nowUs() - start;
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().message(), "no response from " + server.address() + " within 100 ms");
  EXPECT_GE(took, 95'000);
  EXPECT_LT(took, 1'000'000);
  EXPECT_FALSE(client->isOpen());  // mid-frame state is unknown: closed
  EXPECT_FALSE(client->call(request, response, 100ms));
}

TEST(BlockingFramedClient, ConnectFailsWhenNothingListens) {
  testing::TempDir dir;
  auto client = BlockingFramedClient::connect("unix:" + dir.file("none.sock"), 100ms);
  ASSERT_FALSE(client);
  EXPECT_NE(client.error().message().find("none.sock"), std::string::npos)
      << client.error().message();
  EXPECT_FALSE(BlockingFramedClient::connect("tcp:bad", 100ms));
}

}  // namespace
}  // namespace metawall::net
