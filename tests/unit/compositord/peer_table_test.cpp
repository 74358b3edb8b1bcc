// The compositor's peer table (daemons/compositord peer_table.h): whom it takes streams from, as
// a pure function, and the table itself over loopback streams in this process (one event loop,
// no other processes), its peers speaking the handshake with libs/auth's ClientHandshake:
// joining only after the Proof, refusals that say why, a reconnecting peer replacing its old
// stream only once it proved itself, streams that never finish the handshake, bad input that
// closes only its own stream, and who gets what is sent.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "compositor_metrics.h"
#include "metawall/auth/handshake.h"
#include "metawall/auth/stream_key.h"
#include "metawall/net/event_loop.h"
#include "metawall/net/framed_stream.h"
#include "metawall/net/metrics.h"
#include "metawall/pacing/frame_pacing.h"
#include "peer_table.h"

namespace metawall::compositord {
namespace {

using namespace std::chrono_literals;

constexpr uint64_t kFingerprint = 0x1234'5678'9abc'def0;

HelloPolicy masterPolicy() {
  HelloPolicy p;
  p.wall_fingerprint = kFingerprint;
  p.renderers = {0, 2};
  p.compositors = 3;
  p.accepts_compositors = true;
  return p;
}

v1::Hello hello(v1::Hello::Role role, uint32_t id) {
  v1::Hello h;
  h.set_role(role);
  h.set_id(id);
  h.set_version(auth::kStreamProtocolVersion);
  h.set_wall_fingerprint(kFingerprint);
  return h;
}

std::string refusal(const v1::Hello& h, const HelloPolicy& policy) {
  auto r = checkPeer(h, policy);
  return r.ok() ? std::string("accepted") : r.error().message();
}

TEST(CheckPeerTest, AcceptsExpectedRenderersAndTheWallsOtherCompositors) {
  auto r = checkPeer(hello(v1::Hello::RENDERER, 2), masterPolicy());
  ASSERT_TRUE(r.ok()) << r.error().message();
  EXPECT_EQ(*r, (PeerId{PeerRole::kRenderer, 2}));
  auto c = checkPeer(hello(v1::Hello::COMPOSITOR, 2), masterPolicy());
  ASSERT_TRUE(c.ok()) << c.error().message();
  EXPECT_EQ(*c, (PeerId{PeerRole::kCompositor, 2}));
}

TEST(CheckPeerTest, RefusalsSayWhy) {
  const HelloPolicy policy = masterPolicy();
  EXPECT_EQ(refusal(hello(v1::Hello::RENDERER, 1), policy), "renderer 1 is not expected here");
  EXPECT_EQ(refusal(hello(v1::Hello::RENDERER, 3), policy), "renderer 3 is not expected here");
  EXPECT_EQ(refusal(hello(v1::Hello::COMPOSITOR, 0), policy), "compositor 0 is not one of 1..2");
  EXPECT_EQ(refusal(hello(v1::Hello::COMPOSITOR, 3), policy), "compositor 3 is not one of 1..2");
  EXPECT_EQ(refusal(hello(v1::Hello::TOOL, 0), policy),
            "a compositor takes no streams from tool 0");
  EXPECT_EQ(refusal(hello(v1::Hello::STATED, 0), policy),
            "a compositor takes no streams from stated");
  v1::Hello no_role = hello(v1::Hello::RENDERER, 0);
  no_role.clear_role();
  EXPECT_EQ(refusal(no_role, policy), "Hello without a role");

  HelloPolicy follower = policy;
  follower.accepts_compositors = false;
  EXPECT_EQ(refusal(hello(v1::Hello::COMPOSITOR, 1), follower),
            "only the master (compositor 0) accepts compositors");
  EXPECT_EQ(refusal(hello(v1::Hello::RENDERER, 0), follower), "accepted");
}

TEST(CheckPeerTest, LooksAtTheRoleAndIdOnly) {
  // The version, the wall and the last frame are the handshake's to check (libs/auth), before
  // this; a Hello that fails them names an acceptable peer all the same.
  v1::Hello h = hello(v1::Hello::RENDERER, 0);
  h.set_version(1);
  h.set_wall_fingerprint(1);
  h.set_last_frame(pacing::kMaxFrameNumber + 1);
  EXPECT_EQ(refusal(h, masterPolicy()), "accepted");
  HelloPolicy none = masterPolicy();
  none.renderers.clear();
  EXPECT_EQ(refusal(h, none), "renderer 0 is not expected here");
}

// Runs `loop` until `done()` holds or `timeout` passes; returns done().
bool runUntil(net::EventLoop& loop, const std::function<bool()>& done,
              std::chrono::milliseconds timeout = 3000ms) {
  if (done()) return true;
  net::Timer poll(loop, [&] {
    if (done()) loop.stop();
  });
  poll.startPeriodic(1ms);
  loop.runFor(timeout);
  return done();
}

// A peer's end of one stream: what it received, and whether the table closed it.
struct Client {
  std::unique_ptr<net::FramedConnection> stream;
  std::vector<v1::StreamMessage> received;
  bool closed = false;
};

class PeerTableTest : public ::testing::Test {
 protected:
  PeerTableTest() : key(std::array<uint8_t, auth::kStreamKeyBytes>{7, 1, 2, 3}), m(registry) {
    PeerTable::Events events;
    events.on_joined = [this](PeerId p, uint64_t last_frame, net::FramedConnection& s) {
      joined.push_back(p);
      last_frames.push_back(last_frame);
      if (send_on_join) s.send(*send_on_join);
    };
    events.on_left = [this](PeerId p) { left.push_back(p); };
    events.on_fragment = [this](v1::Fragment& f, size_t) { fragments.push_back(f.frame()); };
    events.on_swap_ready = [this](uint32_t id, uint64_t frame) {
      swap_ready.push_back({id, frame});
    };
    pixels::FragmentLimits limits;
    limits.viewport_width = 16;
    limits.viewport_height = 16;
    table = std::make_unique<PeerTable>(loop, key, /*self_id=*/0, masterPolicy(), limits, m,
                                        std::move(events));
    auto l = net::FramedListener::listen(
        loop, "127.0.0.1:0",
        [this](std::unique_ptr<net::FramedConnection> c) { table->accept(std::move(c), now_us); });
    EXPECT_TRUE(l.ok()) << l.error().message();
    if (l) listener = std::move(*l);
  }

  // A new stream to the table, connected.
  std::unique_ptr<Client> connect() {
    auto c = std::make_unique<Client>();
    Client* raw = c.get();
    net::FramedCallbacks cb;
    cb.on_message = [raw](std::span<const std::byte> d) {
      v1::StreamMessage msg;
      EXPECT_TRUE(msg.ParseFromArray(d.data(), static_cast<int>(d.size())));
      raw->received.push_back(msg);
    };
    cb.on_closed = [raw](const net::StreamClosed&) { raw->closed = true; };
    bool connected = false;
    cb.on_connected = [&connected] { connected = true; };
    auto s =
        net::connectFramed(loop, fmt::format("127.0.0.1:{}", listener->localPort()), std::move(cb));
    EXPECT_TRUE(s.ok()) << s.error().message();
    if (!s) return c;
    c->stream = std::move(*s);
    const uint64_t accepted = listener->accepted();
    EXPECT_TRUE(runUntil(loop, [&] { return connected && listener->accepted() > accepted; }));
    return c;
  }
  // The first message `c` received within 3 s, taken off its list; an empty message if none.
  v1::StreamMessage next(Client& c) {
    EXPECT_TRUE(runUntil(loop, [&] { return !c.received.empty() || c.closed; }));
    if (c.received.empty()) return {};
    v1::StreamMessage first = c.received.front();
    c.received.erase(c.received.begin());
    return first;
  }
  // Says `handshake`'s Hello on `c`; returns the table's answer (empty if none).
  v1::StreamMessage sayHello(Client& c, auth::ClientHandshake& handshake, uint64_t last_frame = 0) {
    c.stream->send(handshake.hello(last_frame));
    return next(c);
  }
  // A new stream that completes the handshake as `role` `id` with the wall's key and joins.
  std::unique_ptr<Client> join(v1::Hello::Role role, uint32_t id, uint64_t last_frame = 0) {
    auto c = connect();
    auth::ClientHandshake handshake(key, {role, id}, kFingerprint, {v1::Hello::COMPOSITOR, 0});
    const v1::StreamMessage challenge = sayHello(*c, handshake, last_frame);
    EXPECT_TRUE(challenge.has_challenge()) << challenge.DebugString();
    v1::StreamMessage proof;
    const auto refused = handshake.onChallenge(challenge.challenge(), *proof.mutable_proof());
    EXPECT_FALSE(refused) << refused->message;
    const size_t before = joined.size();
    c->stream->send(proof);
    EXPECT_TRUE(runUntil(loop, [&] { return joined.size() > before; }));
    return c;
  }
  // Waits for `c` to get a Refused and be closed; returns the Refused's reason.
  std::string refusedReason(Client& c) {
    const v1::StreamMessage answer = next(c);
    EXPECT_TRUE(answer.has_refused()) << answer.DebugString();
    EXPECT_TRUE(runUntil(loop, [&] { return c.closed; })) << "a refused stream is closed";
    return answer.refused().reason();
  }
  uint64_t authFailures(std::string_view reason) { return m.auth_failures.with(reason).value(); }
  uint64_t closedBy(std::string_view reason) { return m.closed.with(reason).value(); }

  net::EventLoop loop;
  auth::StreamKey key;
  net::MetricsRegistry registry;
  CompositorMetrics m;
  int64_t now_us = 1'000'000;
  std::optional<v1::StreamMessage> send_on_join;
  std::vector<PeerId> joined, left;
  std::vector<uint64_t> last_frames;
  std::vector<uint64_t> fragments;
  std::vector<std::pair<uint32_t, uint64_t>> swap_ready;
  std::unique_ptr<PeerTable> table;
  std::unique_ptr<net::FramedListener> listener;
};

TEST_F(PeerTableTest, HelloJoinsAndAClosedStreamLeaves) {
  send_on_join.emplace();
  send_on_join->mutable_grant()->set_frame(41);
  auto r = join(v1::Hello::RENDERER, 2, 40);
  ASSERT_EQ(joined.size(), 1u);
  EXPECT_EQ(joined[0], (PeerId{PeerRole::kRenderer, 2}));
  EXPECT_EQ(last_frames[0], 40u);
  EXPECT_EQ(table->renderers(), 1u);
  EXPECT_TRUE(runUntil(loop, [&] { return !r->received.empty(); }))
      << "what the daemon sends on join arrives";
  EXPECT_EQ(r->received[0].grant().frame(), 41u);

  auto c = join(v1::Hello::COMPOSITOR, 1);
  EXPECT_EQ(table->compositors(), 1u);
  r->stream.reset();  // the renderer goes away
  EXPECT_TRUE(runUntil(loop, [&] { return !left.empty(); }));
  EXPECT_EQ(left[0], (PeerId{PeerRole::kRenderer, 2}));
  EXPECT_EQ(table->renderers(), 0u);
  EXPECT_EQ(table->compositors(), 1u);
  EXPECT_EQ(closedBy("peer_closed"), 1u);
}

TEST_F(PeerTableTest, PeerThatReconnectsReplacesItsOldStreamWithoutLeaving) {
  auto first = join(v1::Hello::RENDERER, 0);
  auto second = join(v1::Hello::RENDERER, 0, 12);
  ASSERT_EQ(joined.size(), 2u);
  EXPECT_EQ(joined[1], (PeerId{PeerRole::kRenderer, 0}));
  EXPECT_EQ(last_frames[1], 12u);
  EXPECT_TRUE(runUntil(loop, [&] { return first->closed; })) << "the old stream is closed";
  EXPECT_TRUE(left.empty()) << "the renderer never left";
  EXPECT_EQ(table->renderers(), 1u);
  EXPECT_EQ(closedBy("replaced"), 1u);

  // Grants reach the new stream only.
  v1::StreamMessage grant;
  grant.mutable_grant()->set_frame(5);
  table->sendToAll(grant);
  EXPECT_TRUE(runUntil(loop, [&] { return !second->received.empty(); }));
  EXPECT_TRUE(first->received.empty());

  second->stream.reset();
  EXPECT_TRUE(runUntil(loop, [&] { return !left.empty(); }));
  EXPECT_EQ(left.size(), 1u);
  EXPECT_EQ(table->renderers(), 0u);
}

TEST_F(PeerTableTest, StreamThatDoesNotFinishTheHandshakeIsClosedAfterFiveSeconds) {
  auto silent = connect();
  auto unproven = connect();
  auth::ClientHandshake handshake(key, {v1::Hello::RENDERER, 2}, kFingerprint,
                                  {v1::Hello::COMPOSITOR, 0});
  ASSERT_TRUE(sayHello(*unproven, handshake).has_challenge());
  auto renderer = join(v1::Hello::RENDERER, 0);
  table->reapUnproven(now_us + 4'900'000);
  loop.runFor(20ms);
  EXPECT_FALSE(silent->closed);
  EXPECT_FALSE(unproven->closed);
  table->reapUnproven(now_us + 5'100'000);
  EXPECT_EQ(refusedReason(*silent), "no Hello within 5 s");
  EXPECT_EQ(refusedReason(*unproven), "no Proof within 5 s of the accept");
  EXPECT_FALSE(renderer->closed) << "a stream that proved itself stays";
  EXPECT_EQ(closedBy("no_hello"), 1u);
  EXPECT_EQ(authFailures("no_hello"), 1u);
  EXPECT_EQ(authFailures("timeout"), 1u);
  EXPECT_TRUE(left.empty());
  EXPECT_EQ(joined.size(), 1u);
}

TEST_F(PeerTableTest, OnlyAProvenStreamJoinsOrGetsWhatIsSentToAll) {
  auto c = connect();
  auth::ClientHandshake handshake(key, {v1::Hello::RENDERER, 2}, kFingerprint,
                                  {v1::Hello::COMPOSITOR, 0});
  const v1::StreamMessage challenge = sayHello(*c, handshake, 40);
  ASSERT_TRUE(challenge.has_challenge());
  EXPECT_EQ(challenge.challenge().role(), v1::Hello::COMPOSITOR);
  EXPECT_EQ(challenge.challenge().id(), 0u);
  // Challenged, not proven: no join, no grant.
  v1::StreamMessage grant;
  grant.mutable_grant()->set_frame(41);
  table->sendToAll(grant);
  loop.runFor(30ms);
  EXPECT_TRUE(joined.empty());
  EXPECT_EQ(table->renderers(), 0u);
  EXPECT_TRUE(c->received.empty()) << c->received.front().DebugString();

  v1::StreamMessage proof;
  ASSERT_FALSE(handshake.onChallenge(challenge.challenge(), *proof.mutable_proof()));
  c->stream->send(proof);
  ASSERT_TRUE(runUntil(loop, [&] { return !joined.empty(); }));
  EXPECT_EQ(joined[0], (PeerId{PeerRole::kRenderer, 2}));
  EXPECT_EQ(last_frames[0], 40u) << "the last frame of the Hello the Proof completed";
  table->sendToAll(grant);
  EXPECT_EQ(next(*c).grant().frame(), 41u);
}

TEST_F(PeerTableTest, RefusedHandshakesSayWhyAndAreCountedUnderTheirReason) {
  auto good = join(v1::Hello::RENDERER, 0);
  auto shake = [&](const auth::StreamKey& with_key, v1::Hello::Role role, uint32_t id) {
    return auth::ClientHandshake(with_key, {role, id}, kFingerprint, {v1::Hello::COMPOSITOR, 0});
  };

  // A Hello of protocol version 1.
  auto old = connect();
  {
    auto h = shake(key, v1::Hello::COMPOSITOR, 1).hello(0);
    h.mutable_hello()->set_version(1);
    old->stream->send(h);
  }
  EXPECT_EQ(refusedReason(*old), "protocol version 1, this build speaks 2");
  EXPECT_EQ(authFailures("version"), 1u);

  // A Hello the policy refuses, after the handshake's own checks passed.
  auto stranger = connect();
  auto stranger_shake = shake(key, v1::Hello::RENDERER, 1);
  stranger->stream->send(stranger_shake.hello(0));
  EXPECT_EQ(refusedReason(*stranger), "renderer 1 is not expected here");
  EXPECT_EQ(authFailures("unexpected_peer"), 1u);

  // Fragments instead of the Proof.
  auto eager = connect();
  auto eager_shake = shake(key, v1::Hello::RENDERER, 0);
  ASSERT_TRUE(sayHello(*eager, eager_shake).has_challenge());
  v1::StreamMessage fragment;
  fragment.mutable_fragment()->set_frame(1);
  fragment.mutable_fragment()->set_renderer_id(0);
  eager->stream->send(fragment);
  EXPECT_EQ(refusedReason(*eager), "the answer to the Challenge is not Proof");
  EXPECT_EQ(authFailures("protocol"), 1u);
  EXPECT_TRUE(fragments.empty());

  // A Proof of random bytes.
  auto forger = connect();
  auto forger_shake = shake(key, v1::Hello::RENDERER, 0);
  ASSERT_TRUE(sayHello(*forger, forger_shake).has_challenge());
  v1::StreamMessage forged;
  forged.mutable_proof()->set_mac(std::string(32, '\x5a'));
  forger->stream->send(forged);
  EXPECT_EQ(refusedReason(*forger),
            "authentication failed: the proof is not the wall's stream key's");
  EXPECT_EQ(authFailures("bad_proof"), 1u);

  // A client with another key finds this compositor's proof wanting and says so.
  const auth::StreamKey other(std::array<uint8_t, auth::kStreamKeyBytes>{9});
  auto wrong = connect();
  auto wrong_shake = shake(other, v1::Hello::RENDERER, 2);
  const v1::StreamMessage challenge = sayHello(*wrong, wrong_shake);
  ASSERT_TRUE(challenge.has_challenge());
  v1::StreamMessage proof;
  const auto refusal = wrong_shake.onChallenge(challenge.challenge(), *proof.mutable_proof());
  ASSERT_TRUE(refusal);
  EXPECT_EQ(refusal->label, "bad_server");
  wrong->stream->send(auth::refusedMessage(refusal->message));
  EXPECT_TRUE(runUntil(loop, [&] { return wrong->closed; }));
  EXPECT_EQ(authFailures("refused"), 1u);

  EXPECT_FALSE(good->closed);
  EXPECT_EQ(joined.size(), 1u);
  EXPECT_EQ(table->renderers(), 1u);
  EXPECT_TRUE(left.empty());
}

TEST_F(PeerTableTest, UnprovenSecondStreamDisplacesNothing) {
  auto first = join(v1::Hello::RENDERER, 0);
  auto second = connect();
  auth::ClientHandshake handshake(key, {v1::Hello::RENDERER, 0}, kFingerprint,
                                  {v1::Hello::COMPOSITOR, 0});
  ASSERT_TRUE(sayHello(*second, handshake).has_challenge());
  loop.runFor(20ms);
  EXPECT_FALSE(first->closed) << "a Hello alone displaces nothing";
  v1::StreamMessage forged;
  forged.mutable_proof()->set_mac(std::string(32, '\0'));
  second->stream->send(forged);
  EXPECT_EQ(refusedReason(*second),
            "authentication failed: the proof is not the wall's stream key's");
  EXPECT_FALSE(first->closed);
  EXPECT_EQ(closedBy("replaced"), 0u);
  EXPECT_EQ(joined.size(), 1u);

  // The first stream still gets the grants.
  v1::StreamMessage grant;
  grant.mutable_grant()->set_frame(3);
  table->sendToAll(grant);
  EXPECT_EQ(next(*first).grant().frame(), 3u);
}

TEST_F(PeerTableTest, BadInputClosesOnlyItsOwnStream) {
  auto good = join(v1::Hello::RENDERER, 0);

  // A first message that is not Hello.
  auto no_hello = connect();
  v1::StreamMessage fragment;
  fragment.mutable_fragment()->set_frame(1);
  no_hello->stream->send(fragment);
  EXPECT_EQ(refusedReason(*no_hello), "the first message is not Hello");
  EXPECT_EQ(authFailures("protocol"), 1u);

  // A Hello without a nonce.
  auto stranger = connect();
  v1::StreamMessage bad_hello;
  *bad_hello.mutable_hello() = hello(v1::Hello::RENDERER, 0);
  stranger->stream->send(bad_hello);
  EXPECT_TRUE(runUntil(loop, [&] { return stranger->closed; }));
  EXPECT_EQ(closedBy("nonce"), 1u);

  // Bytes that are no StreamMessage.
  auto garbage = join(v1::Hello::RENDERER, 2);
  const std::byte junk[] = {std::byte{0xff}, std::byte{0xff}, std::byte{0xff}};
  garbage->stream->sendBytes(junk);
  EXPECT_TRUE(runUntil(loop, [&] { return garbage->closed; }));
  EXPECT_EQ(closedBy("unparseable"), 1u);
  ASSERT_EQ(left.size(), 1u);
  EXPECT_EQ(left[0], (PeerId{PeerRole::kRenderer, 2}));

  // A compositor's SwapReady under another compositor's id.
  auto liar = join(v1::Hello::COMPOSITOR, 1);
  v1::StreamMessage ready;
  ready.mutable_swap_ready()->set_frame(3);
  ready.mutable_swap_ready()->set_compositor_id(2);
  liar->stream->send(ready);
  EXPECT_TRUE(runUntil(loop, [&] { return liar->closed; }));
  EXPECT_EQ(closedBy("protocol"), 2u) << "the stream that began without Hello, and this one";
  EXPECT_EQ(authFailures("protocol"), 1u) << "this one had proved itself: not a handshake's";
  EXPECT_TRUE(swap_ready.empty());

  EXPECT_FALSE(good->closed);
  EXPECT_EQ(table->renderers(), 1u);
  EXPECT_EQ(table->compositors(), 0u);
}

// A TCP connection to the table's listener that writes `bytes` and closes: input that no
// FramedConnection of ours would send.
void sendRawAndClose(uint16_t port, std::span<const unsigned char> bytes) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  ASSERT_EQ(::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL),
            static_cast<ssize_t>(bytes.size()));
  ::close(fd);
}

TEST_F(PeerTableTest, StreamThatEndsByItselfIsCountedUnderItsCloseReason) {
  // A length prefix of 100 bytes, then 3 of them: the peer hangs up in the middle of a frame.
  const unsigned char truncated[] = {100, 0, 0, 0, 1, 2, 3};
  sendRawAndClose(listener->localPort(), truncated);
  EXPECT_TRUE(runUntil(loop, [&] { return closedBy("truncated") == 1; }));
  // A length prefix far above any message of ours.
  const unsigned char oversized[] = {0xff, 0xff, 0xff, 0xff};
  sendRawAndClose(listener->localPort(), oversized);
  EXPECT_TRUE(runUntil(loop, [&] { return closedBy("framing") == 1; }));
  EXPECT_EQ(closedBy("peer_closed"), 0u);
  EXPECT_EQ(closedBy("error"), 0u);
}

TEST_F(PeerTableTest, FragmentsPassOnlyFromTheirOwnRendererAndValid) {
  auto r0 = join(v1::Hello::RENDERER, 0);
  v1::StreamMessage msg;
  v1::Fragment* f = msg.mutable_fragment();
  f->set_frame(7);
  f->set_renderer_id(0);
  f->set_scale(1);
  f->set_width(16);
  f->set_height(16);
  f->set_empty(true);
  r0->stream->send(msg);
  EXPECT_TRUE(runUntil(loop, [&] { return !fragments.empty(); }));
  EXPECT_EQ(fragments, (std::vector<uint64_t>{7}));

  // Past the viewport of the limits: the stream is closed.
  f->set_frame(8);
  f->set_width(17);
  r0->stream->send(msg);
  EXPECT_TRUE(runUntil(loop, [&] { return r0->closed; }));
  EXPECT_EQ(m.dropped.with("bad_fragment").value(), 1u);

  // Another renderer's fragment on renderer 2's stream.
  auto r2 = join(v1::Hello::RENDERER, 2);
  f->set_frame(9);
  f->set_width(16);
  f->set_renderer_id(0);
  r2->stream->send(msg);
  EXPECT_TRUE(runUntil(loop, [&] { return r2->closed; }));
  EXPECT_EQ(m.dropped.with("bad_fragment").value(), 2u);
  EXPECT_EQ(closedBy("bad_fragment"), 2u);
  EXPECT_EQ(fragments, (std::vector<uint64_t>{7}));
  EXPECT_EQ(left.size(), 2u);
}

TEST_F(PeerTableTest, SwapReadysAndReleasesGoBetweenTheMasterAndItsCompositors) {
  auto renderer = join(v1::Hello::RENDERER, 0);
  auto c1 = join(v1::Hello::COMPOSITOR, 1);
  v1::StreamMessage ready;
  ready.mutable_swap_ready()->set_frame(3);
  ready.mutable_swap_ready()->set_compositor_id(1);
  c1->stream->send(ready);
  EXPECT_TRUE(runUntil(loop, [&] { return !swap_ready.empty(); }));
  EXPECT_EQ(swap_ready[0], (std::pair<uint32_t, uint64_t>{1, 3}));

  v1::StreamMessage release;
  release.mutable_swap_release()->set_frame(3);
  table->sendToCompositors(release);
  EXPECT_TRUE(runUntil(loop, [&] { return !c1->received.empty(); }));
  loop.runFor(20ms);
  EXPECT_TRUE(renderer->received.empty()) << "renderers get no releases";
  EXPECT_EQ(table->pendingBytes(), 0u);
}

}  // namespace
}  // namespace metawall::compositord
