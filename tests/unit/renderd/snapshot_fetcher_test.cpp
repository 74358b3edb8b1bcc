// The snapshot fetcher (daemons/renderd snapshot_fetcher.h) against a peer that speaks stated's
// query protocol on a loopback socket, its handshake through stated's own gate (state::QueryGate),
// and answers as each test says: answers in request order, the newest snapshot kept, refusals,
// garbage, responses nobody asked for, a lost stream, and a stated that fails the handshake or
// has no key.
#include "snapshot_fetcher.h"

#include <gtest/gtest.h>

#include <array>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "metawall/auth/stream_key.h"
#include "metawall/core/log.h"
#include "metawall/net/event_loop.h"
#include "metawall/net/framed_stream.h"
#include "metawall/net/metrics.h"
#include "metawall/state/query_gate.h"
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

constexpr uint64_t kFingerprint = 0x5eed;
constexpr uint32_t kRenderer = 2;

auth::StreamKey keyOf(uint8_t fill) {
  std::array<uint8_t, auth::kStreamKeyBytes> bytes{};
  bytes.fill(fill);
  return auth::StreamKey(bytes);
}

// stated's side of the stream: the handshake as stated's gate judges it, then records the frames
// asked and answers when told.
struct StatedPeer {
  net::EventLoop& loop;
  state::QueryAccess access;
  std::unique_ptr<net::FramedListener> listener;
  std::unique_ptr<net::FramedConnection> conn;
  std::optional<state::QueryGate> gate;  // the current stream's
  int accepted = 0;
  std::vector<uint64_t> asked;

  StatedPeer(net::EventLoop& l, const auth::StreamKey* key) : loop(l) {
    access.key = key;
    access.wall_fingerprint = kFingerprint;
    access.renderer_ids = {0, 1, kRenderer};
    auto r = net::FramedListener::listen(
        loop, "tcp:127.0.0.1:0", [this](std::unique_ptr<net::FramedConnection> c) {
          net::FramedCallbacks cb;
          cb.on_message = [this](std::span<const std::byte> d) {
            v1::QueryRequest request;
            EXPECT_TRUE(request.ParseFromArray(d.data(), static_cast<int>(d.size())));
            v1::QueryResponse reply;
            const auto decision = gate->onRequest(request, reply);
            if (decision.action == state::QueryGate::Action::kServe) {
              asked.push_back(request.snapshot_frame());
            } else {
              // stated closes after a refusal; the fetcher closes on reading it, which is what
              // the tests look at.
              EXPECT_TRUE(conn->send(reply));
            }
          };
          c->setCallbacks(std::move(cb));
          conn = std::move(c);
          gate.emplace(access);
          ++accepted;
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
  // `stated_key_fill`: the bytes of the key stated holds (the renderer's is all 7s); nullopt:
  // stated has none.
  explicit Fixture(std::optional<uint8_t> stated_key_fill = 7)
      : stated_key(stated_key_fill ? std::optional<auth::StreamKey>(keyOf(*stated_key_fill))
                                   : std::nullopt),
        stated(loop, stated_key ? &*stated_key : nullptr) {
    start();
  }

  net::EventLoop loop;
  const auth::StreamKey key = keyOf(7);  // the renderer's
  const std::optional<auth::StreamKey> stated_key;
  StatedPeer stated;
  net::MetricsRegistry registry;
  net::CounterFamily& dropped = registry.counterFamily("dropped_total", "dropped", "reason");
  net::CounterFamily& auth_failures =
      registry.counterFamily("auth_failures_total", "failed handshakes", "reason");
  net::CounterFamily& streams_closed =
      registry.counterFamily("streams_closed_total", "streams closed", "reason");
  core::RateLimitedLog log{2.0, 10.0};
  std::vector<Seen> seen;
  std::unique_ptr<SnapshotFetcher> fetcher;

  void start() {
    auto f = SnapshotFetcher::create(
        loop, stated.address(), SnapshotFetcher::Identity{&key, kRenderer, kFingerprint},
        SnapshotFetcher::Counters{dropped, auth_failures, streams_closed}, log,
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

  static uint64_t valueFor(const net::CounterFamily& family, const std::string& reason) {
    const auto& c = family.counters();
    const auto it = c.find(reason);
    return it == c.end() ? 0 : it->second.value();
  }
  uint64_t droppedFor(const std::string& reason) { return valueFor(dropped, reason); }
  uint64_t authFailuresFor(const std::string& reason) { return valueFor(auth_failures, reason); }
  uint64_t closedFor(const std::string& reason) { return valueFor(streams_closed, reason); }
};

TEST(SnapshotFetcherTest, AsksNothingBeforeTheHandshakeAndIsUpOnceStatedAuthenticatedIt) {
  Fixture t;
  ASSERT_TRUE(t.fetcher);
  ASSERT_TRUE(t.connect());
  ASSERT_TRUE(t.stated.gate->authenticated());  // stated checked our Proof before we asked
  EXPECT_EQ(t.stated.gate->client(), (auth::Party{v1::Hello::RENDERER, kRenderer}));
  ASSERT_TRUE(t.fetcher->request(3));
  ASSERT_TRUE(runUntil(t.loop, [&] { return t.stated.asked.size() == 1; }));
  EXPECT_EQ(t.stated.asked, std::vector<uint64_t>{3});
  EXPECT_TRUE(t.auth_failures.counters().empty());
}

TEST(SnapshotFetcherTest, StatedWithAnotherKeyFailsItsProofAndIsDialledAgain) {
  Fixture t(8);
  ASSERT_TRUE(t.fetcher);
  ASSERT_TRUE(runUntil(t.loop, [&] { return t.authFailuresFor("bad_server") >= 1; }));
  EXPECT_FALSE(t.fetcher->isConnected());
  EXPECT_FALSE(t.fetcher->request(1));
  EXPECT_FALSE(t.stated.gate->authenticated());  // no Proof went to it
  // Dialled again, after the backoff, and refused again: never up.
  ASSERT_TRUE(runUntil(t.loop, [&] { return t.stated.accepted >= 2; }));
  EXPECT_TRUE(t.stated.asked.empty());
}

TEST(SnapshotFetcherTest, StatedWithoutAKeyRefusesUsAndNothingIsAsked) {
  Fixture t(std::nullopt);
  ASSERT_TRUE(t.fetcher);
  ASSERT_TRUE(runUntil(t.loop, [&] { return t.authFailuresFor("refused") >= 1; }));
  EXPECT_FALSE(t.fetcher->isConnected());
  EXPECT_FALSE(t.fetcher->request(1));
  EXPECT_TRUE(t.stated.asked.empty());
}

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
  // Counted under the stream's own end, named for the peer as every daemon names its links.
  EXPECT_EQ(t.closedFor("stated_peer_closed"), 1u);
  EXPECT_EQ(t.streams_closed.counters().size(), 1u);
  // The stream comes back by itself and asks again.
  ASSERT_TRUE(t.connect());
  EXPECT_TRUE(t.fetcher->request(3));
  ASSERT_TRUE(runUntil(t.loop, [&] { return t.stated.asked.size() == 3; }));
  EXPECT_EQ(t.stated.asked.back(), 3u);
}

}  // namespace
}  // namespace metawall::renderd
