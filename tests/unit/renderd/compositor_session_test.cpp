// A renderer's compositor stream (daemons/renderd compositor_session.h) against the real
// accepting side of the handshake (auth::ServerHandshake): when the stream is up, and what each
// message from the compositor makes the renderer do before and after.
#include "compositor_session.h"

#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <string>

#include "metawall/auth/handshake.h"
#include "metawall/auth/stream_key.h"
#include "metawall/pacing/frame_pacing.h"

namespace metawall::renderd {
namespace {

using Action = CompositorSession::Outcome::Action;

constexpr uint64_t kFingerprint = 0x1234abcd5678ef00;
constexpr uint32_t kRenderer = 3;

auth::StreamKey keyOf(uint8_t fill) {
  std::array<uint8_t, auth::kStreamKeyBytes> bytes{};
  bytes.fill(fill);
  return auth::StreamKey(bytes);
}

// Compositor `id`'s side of a stream, as compositord's PeerTable does it.
auth::ServerHandshake serverOf(const auth::StreamKey& key, uint32_t id) {
  return auth::ServerHandshake(key, auth::Party{v1::Hello::COMPOSITOR, id}, kFingerprint,
                               pacing::kMaxFrameNumber);
}

v1::StreamMessage challengeTo(auth::ServerHandshake& server, const v1::StreamMessage& hello) {
  v1::StreamMessage m;
  EXPECT_TRUE(hello.has_hello());
  const auto refusal = server.onHello(hello.hello(), *m.mutable_challenge());
  EXPECT_FALSE(refusal) << refusal->message;
  return m;
}

v1::StreamMessage grantOf(uint64_t frame) {
  v1::StreamMessage m;
  m.mutable_grant()->set_frame(frame);
  return m;
}

// Brings `session` up against `server`; false (with the test failed) when it does not come up.
bool handshake(CompositorSession& session, auth::ServerHandshake& server, uint64_t last_frame) {
  const v1::StreamMessage challenge = challengeTo(server, session.hello(last_frame));
  const CompositorSession::Outcome o = session.onMessage(challenge);
  EXPECT_EQ(o.action, Action::kSendProof) << o.label << ": " << o.detail;
  EXPECT_TRUE(o.reply.has_proof());
  const auto refusal = server.onProof(o.reply.proof());
  EXPECT_FALSE(refusal) << refusal->message;
  return o.action == Action::kSendProof && !refusal && session.up();
}

TEST(CompositorSessionTest, TheCompositorDialledProvesItselfAndTheStreamComesUp) {
  const auto key = keyOf(7);
  CompositorSession session(key, kRenderer, 0, kFingerprint);
  EXPECT_EQ(session.name(), "compositor 0");
  auto server = serverOf(key, 0);
  const v1::StreamMessage hello = session.hello(41);
  ASSERT_TRUE(hello.has_hello());
  EXPECT_EQ(hello.hello().role(), v1::Hello::RENDERER);
  EXPECT_EQ(hello.hello().id(), kRenderer);
  EXPECT_EQ(hello.hello().wall_fingerprint(), kFingerprint);
  EXPECT_EQ(hello.hello().version(), auth::kStreamProtocolVersion);
  EXPECT_EQ(hello.hello().last_frame(), 41u);
  EXPECT_EQ(hello.hello().nonce().size(), auth::kNonceBytes);
  EXPECT_FALSE(session.up());  // said Hello, nothing proven yet

  const CompositorSession::Outcome o = session.onMessage(challengeTo(server, hello));
  ASSERT_EQ(o.action, Action::kSendProof);
  EXPECT_TRUE(session.up());
  EXPECT_FALSE(server.onProof(o.reply.proof()));  // our Proof is the key's
  EXPECT_TRUE(server.proven());
}

TEST(CompositorSessionTest, FakeMasterWithoutTheKeyIsRefusedAsBadServer) {
  const auto key = keyOf(7);
  CompositorSession session(key, kRenderer, 0, kFingerprint);
  session.hello(0);
  // What a master without the key can do: a well-formed Challenge with random bytes.
  v1::StreamMessage fake;
  fake.mutable_challenge()->set_role(v1::Hello::COMPOSITOR);
  fake.mutable_challenge()->set_id(0);
  const auto nonce = auth::randomNonce();
  const auto mac = auth::randomNonce();
  fake.mutable_challenge()->set_nonce(std::string(nonce.begin(), nonce.end()));
  fake.mutable_challenge()->set_mac(std::string(mac.begin(), mac.end()));
  const CompositorSession::Outcome o = session.onMessage(fake);
  EXPECT_EQ(o.action, Action::kRefuse);
  EXPECT_EQ(o.label, "bad_server");
  ASSERT_TRUE(o.reply.has_refused());  // a Refused, never a Proof
  EXPECT_EQ(o.reply.refused().reason(), o.detail);
  EXPECT_NE(o.detail.find("compositor 0 does not hold the wall's stream key"), std::string::npos)
      << o.detail;
  EXPECT_FALSE(session.up());
  // Nothing it sends is taken: its grant of any frame is a protocol error.
  const CompositorSession::Outcome g = session.onMessage(grantOf(1));
  EXPECT_EQ(g.action, Action::kClose);
  EXPECT_EQ(g.label, "grant_before_proof");
}

TEST(CompositorSessionTest, MasterWithAnotherKeyIsRefusedAsBadServer) {
  const auto key = keyOf(7);
  const auto other = keyOf(8);
  CompositorSession session(key, kRenderer, 0, kFingerprint);
  auto server = serverOf(other, 0);
  const CompositorSession::Outcome o = session.onMessage(challengeTo(server, session.hello(0)));
  EXPECT_EQ(o.action, Action::kRefuse);
  EXPECT_EQ(o.label, "bad_server");
  EXPECT_FALSE(session.up());
}

TEST(CompositorSessionTest, CompositorThatIsNotTheOneDialledIsRefused) {
  const auto key = keyOf(7);
  CompositorSession session(key, kRenderer, 0, kFingerprint);
  auto server = serverOf(key, 1);  // holds the key, but is compositor 1 where 0 was dialled
  const CompositorSession::Outcome o = session.onMessage(challengeTo(server, session.hello(0)));
  EXPECT_EQ(o.action, Action::kRefuse);
  EXPECT_EQ(o.label, "bad_server");
  EXPECT_NE(o.detail.find("compositor 1 answered where compositor 0 was dialled"),
            std::string::npos)
      << o.detail;
}

TEST(CompositorSessionTest, ChallengeOfAnEarlierStreamProvesNothingOnANewOne) {
  const auto key = keyOf(7);
  CompositorSession session(key, kRenderer, 0, kFingerprint);
  auto server = serverOf(key, 0);
  const v1::StreamMessage recorded = challengeTo(server, session.hello(5));
  session.reset();  // the stream was lost and came back
  session.hello(5);
  const CompositorSession::Outcome o = session.onMessage(recorded);
  EXPECT_EQ(o.action, Action::kRefuse);
  EXPECT_EQ(o.label, "bad_server");
}

TEST(CompositorSessionTest, ChallengeBeforeOurHelloIsRefusedAndASecondOneCloses) {
  const auto key = keyOf(7);
  CompositorSession session(key, kRenderer, 0, kFingerprint);
  auto server = serverOf(key, 0);
  // A Challenge answering an earlier stream's Hello, on a stream that has said nothing yet.
  const v1::StreamMessage early = challengeTo(server, session.hello(0));
  session.reset();
  CompositorSession::Outcome o = session.onMessage(early);
  EXPECT_EQ(o.action, Action::kRefuse);
  EXPECT_EQ(o.label, "protocol");
  EXPECT_TRUE(o.reply.has_refused());

  auto fresh = serverOf(key, 0);
  ASSERT_TRUE(handshake(session, fresh, 0));
  o = session.onMessage(early);
  EXPECT_EQ(o.action, Action::kClose);
  EXPECT_EQ(o.label, "compositor_protocol");
}

TEST(CompositorSessionTest, OnlyTheMastersGrantsOnAProvenStreamAreTaken) {
  const auto key = keyOf(7);
  CompositorSession master(key, kRenderer, 0, kFingerprint);
  // Before the Hello and after it, before the proof: a protocol error that closes the stream.
  EXPECT_EQ(master.onMessage(grantOf(1)).action, Action::kClose);
  master.hello(0);
  EXPECT_EQ(master.onMessage(grantOf(1)).label, "grant_before_proof");
  auto server0 = serverOf(key, 0);
  ASSERT_TRUE(handshake(master, server0, 0));
  const v1::StreamMessage g = grantOf(9);
  const CompositorSession::Outcome o = master.onMessage(g);
  ASSERT_EQ(o.action, Action::kGrant);
  ASSERT_NE(o.grant, nullptr);
  EXPECT_EQ(o.grant->frame(), 9u);  // the range is the GrantQueue's to judge

  CompositorSession follower(key, kRenderer, 1, kFingerprint);
  auto server1 = serverOf(key, 1);
  ASSERT_TRUE(handshake(follower, server1, 0));
  const CompositorSession::Outcome d = follower.onMessage(grantOf(10));
  EXPECT_EQ(d.action, Action::kDrop);  // dropped; the stream stays
  EXPECT_EQ(d.label, "grant_not_master");
  EXPECT_TRUE(follower.up());
}

TEST(CompositorSessionTest, RefusedIsReportedWithItsReason) {
  const auto key = keyOf(7);
  CompositorSession session(key, kRenderer, 0, kFingerprint);
  session.hello(0);
  CompositorSession::Outcome o =
      session.onMessage(auth::refusedMessage("protocol version 1, this build speaks 2"));
  EXPECT_EQ(o.action, Action::kRefused);
  EXPECT_EQ(o.label, "refused");
  EXPECT_EQ(o.detail, "protocol version 1, this build speaks 2");
  // A reason as long as a stream message is cut for the log.
  o = session.onMessage(auth::refusedMessage(std::string(100000, 'x')));
  EXPECT_EQ(o.action, Action::kRefused);
  EXPECT_LT(o.detail.size(), 300u);
}

TEST(CompositorSessionTest, OtherMessagesCloseAStreamBeforeItsProofAndAreDroppedAfter) {
  const auto key = keyOf(7);
  CompositorSession session(key, kRenderer, 2, kFingerprint);
  session.hello(0);
  v1::StreamMessage release;
  release.mutable_swap_release()->set_frame(3);
  CompositorSession::Outcome o = session.onMessage(release);
  EXPECT_EQ(o.action, Action::kClose);
  EXPECT_EQ(o.label, "compositor_protocol");
  EXPECT_NE(o.detail.find("SwapRelease before the handshake"), std::string::npos) << o.detail;
  EXPECT_EQ(session.onMessage(v1::StreamMessage()).action, Action::kClose);

  session.reset();
  auto server = serverOf(key, 2);
  ASSERT_TRUE(handshake(session, server, 0));
  o = session.onMessage(release);
  EXPECT_EQ(o.action, Action::kDrop);
  EXPECT_EQ(o.label, "compositor_protocol");
  EXPECT_TRUE(session.up());
  // A lost stream is down until its next handshake.
  session.reset();
  EXPECT_FALSE(session.up());
  EXPECT_EQ(session.onMessage(grantOf(4)).action, Action::kClose);
}

}  // namespace
}  // namespace metawall::renderd
