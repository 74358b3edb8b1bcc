// The snapshot fetcher (daemons/renderd snapshot_fetcher.h) against a peer that speaks stated's
// query protocol on a loopback socket and answers as each test says: answers in request order,
// the newest snapshot kept, refusals, garbage, responses nobody asked for, and a lost stream.
#include "snapshot_fetcher.h"

#include <gtest/gtest.h>

#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "metawall/core/log.h"
#include "metawall/net/event_loop.h"
#include "metawall/net/framed_stream.h"
#include "metawall/net/metrics.h"
#include "run_until.h"

namespace metawall::renderd {
namespace {

using testing::runUntil;

// What the fetcher's callback was told, copied out of the call.
struct Seen {
  uint64_t frame = 0;
  std::optional<uint64_t> snapshot_frame;  // set when a snapshot came
  std::string problem;
  std::string detail;
};

// stated's side of the stream: records the frames asked and answers when told.
struct StatedPeer {
  net::EventLoop& loop;
  std::unique_ptr<net::FramedListener> listener;
  std::unique_ptr<net::FramedConnection> conn;
  std::vector<uint64_t> asked;

  explicit StatedPeer(net::EventLoop& l) : loop(l) {
    auto r = net::FramedListener::listen(
        loop, "tcp:127.0.0.1:0", [this](std::unique_ptr<net::FramedConnection> c) {
          net::FramedCallbacks cb;
          cb.on_message = [this](std::span<const std::byte> d) {
            v1::QueryRequest request;
            EXPECT_TRUE(request.ParseFromArray(d.data(), static_cast<int>(d.size())));
            asked.push_back(request.snapshot_frame());
          };
          c->setCallbacks(std::move(cb));
          conn = std::move(c);
        });
    EXPECT_TRUE(r) << r.error().message();
    if (r) listener = std::move(*r);
  }
  std::string address() const { return listener->localAddress(); }
  void answerSnapshot(uint64_t frame) {
    v1::QueryResponse response;
    response.mutable_snapshot()->set_frame(frame);
    ASSERT_TRUE(conn->send(response));
  }
  void answerError(const std::string& error) {
    v1::QueryResponse response;
    response.set_error(error);
    ASSERT_TRUE(conn->send(response));
  }
  void answerGarbage() {
    const std::byte junk[] = {std::byte{0xff}, std::byte{0xff}, std::byte{0xff}};
    ASSERT_TRUE(conn->sendBytes(junk));
  }
};

struct Fixture {
  net::EventLoop loop;
  StatedPeer stated{loop};
  net::MetricsRegistry registry;
  net::CounterFamily& dropped = registry.counterFamily("dropped_total", "dropped", "reason");
  core::RateLimitedLog log{2.0, 10.0};
  std::vector<Seen> seen;
  std::unique_ptr<SnapshotFetcher> fetcher;

  Fixture() {
    auto f = SnapshotFetcher::create(loop, stated.address(), dropped, log,
                                     [this](const SnapshotFetcher::Answer& a) {
                                       Seen s;
                                       s.frame = a.frame;
                                       if (a.snapshot != nullptr) {
                                         s.snapshot_frame = a.snapshot->frame();
                                       }
                                       s.problem = std::string(a.problem);
                                       s.detail = a.detail;
                                       seen.push_back(s);
                                     });
    EXPECT_TRUE(f) << f.error().message();
    if (f) fetcher = std::move(*f);
  }
  bool connect() {
    return runUntil(loop, [&] { return fetcher->isConnected() && stated.conn != nullptr; });
  }
  uint64_t droppedFor(const std::string& reason) {
    const auto& c = dropped.counters();
    const auto it = c.find(reason);
    return it == c.end() ? 0 : it->second.value();
  }
};

TEST(SnapshotFetcherTest, RequestBeforeStatedIsReachedAsksNothing) {
  Fixture t;
  ASSERT_TRUE(t.fetcher);
  EXPECT_FALSE(t.fetcher->isConnected());  // the first attempt is made from the loop
  EXPECT_FALSE(t.fetcher->request(1));
  EXPECT_EQ(t.fetcher->unanswered(), 0u);
  EXPECT_EQ(t.fetcher->lastSnapshot().frame(), 0u);  // the default view
}

TEST(SnapshotFetcherTest, AnswersGoToTheOldestFrameAskedAndTheNewestSnapshotIsKept) {
  Fixture t;
  ASSERT_TRUE(t.fetcher);
  ASSERT_TRUE(t.connect());
  ASSERT_TRUE(t.fetcher->request(5));
  ASSERT_TRUE(t.fetcher->request(6));
  ASSERT_TRUE(t.fetcher->request(7));
  EXPECT_EQ(t.fetcher->unanswered(), 3u);
  ASSERT_TRUE(runUntil(t.loop, [&] { return t.stated.asked.size() == 3; }));
  EXPECT_EQ(t.stated.asked, (std::vector<uint64_t>{5, 6, 7}));

  t.stated.answerSnapshot(5);
  t.stated.answerError("frame 6 is too old");
  // A snapshot older than the newest one that arrived does not become the last known state.
  t.stated.answerSnapshot(4);
  ASSERT_TRUE(runUntil(t.loop, [&] { return t.seen.size() == 3; }));
  EXPECT_EQ(t.seen[0].frame, 5u);
  EXPECT_EQ(t.seen[0].snapshot_frame, 5u);
  EXPECT_EQ(t.seen[1].frame, 6u);
  EXPECT_FALSE(t.seen[1].snapshot_frame);
  EXPECT_EQ(t.seen[1].problem, "stated_refused");
  EXPECT_EQ(t.seen[1].detail, "frame 6 is too old");
  EXPECT_EQ(t.seen[2].frame, 7u);
  EXPECT_EQ(t.seen[2].snapshot_frame, 4u);
  EXPECT_EQ(t.fetcher->lastSnapshot().frame(), 5u);
  EXPECT_EQ(t.fetcher->unanswered(), 0u);
}

TEST(SnapshotFetcherTest, GarbageAnswersItsFrameWithoutASnapshotAndStrayResponsesAreDropped) {
  Fixture t;
  ASSERT_TRUE(t.fetcher);
  ASSERT_TRUE(t.connect());
  ASSERT_TRUE(t.fetcher->request(9));
  ASSERT_TRUE(runUntil(t.loop, [&] { return t.stated.asked.size() == 1; }));
  t.stated.answerGarbage();
  ASSERT_TRUE(runUntil(t.loop, [&] { return t.seen.size() == 1; }));
  EXPECT_EQ(t.seen[0].frame, 9u);
  EXPECT_EQ(t.seen[0].problem, "stated_unparseable");
  EXPECT_EQ(t.droppedFor("stated_unparseable"), 1u);

  t.stated.answerSnapshot(10);  // nobody asked
  ASSERT_TRUE(runUntil(t.loop, [&] { return t.droppedFor("stated_unexpected") == 1; }));
  EXPECT_EQ(t.seen.size(), 1u);
  EXPECT_EQ(t.fetcher->lastSnapshot().frame(), 0u);  // a stray snapshot is not trusted
  EXPECT_TRUE(t.fetcher->isConnected());             // and the stream goes on
}

TEST(SnapshotFetcherTest, LostStreamAnswersEveryOpenRequestAsUnreachable) {
  Fixture t;
  ASSERT_TRUE(t.fetcher);
  ASSERT_TRUE(t.connect());
  ASSERT_TRUE(t.fetcher->request(1));
  ASSERT_TRUE(t.fetcher->request(2));
  ASSERT_TRUE(runUntil(t.loop, [&] { return t.stated.asked.size() == 2; }));
  t.stated.conn.reset();  // stated goes away
  ASSERT_TRUE(runUntil(t.loop, [&] { return t.seen.size() == 2; }));
  EXPECT_EQ(t.seen[0].frame, 1u);
  EXPECT_EQ(t.seen[0].problem, "stated_unreachable");
  EXPECT_EQ(t.seen[1].frame, 2u);
  EXPECT_EQ(t.seen[1].problem, "stated_unreachable");
  EXPECT_EQ(t.fetcher->unanswered(), 0u);
  // The stream comes back by itself and asks again.
  ASSERT_TRUE(t.connect());
  EXPECT_TRUE(t.fetcher->request(3));
  ASSERT_TRUE(runUntil(t.loop, [&] { return t.stated.asked.size() == 3; }));
  EXPECT_EQ(t.stated.asked.back(), 3u);
}

}  // namespace
}  // namespace metawall::renderd
