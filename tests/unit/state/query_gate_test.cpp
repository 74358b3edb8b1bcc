#include "metawall/state/query_gate.h"

#include <gtest/gtest.h>

#include <vector>

namespace metawall::state {
namespace {

constexpr uint64_t kWall = 0x1234'5678'9abc'def0ull;
const std::vector<uint8_t> kKeyBytes(32, 0x5a);
const std::vector<uint8_t> kOtherKeyBytes(32, 0xa5);
constexpr auth::Party kStated{v1::Hello::STATED, 0};

using Action = QueryGate::Action;

// A client's side of the handshake, driven by hand through a gate.
class Client {
 public:
  Client(const auth::StreamKey& key, auth::Party self, uint64_t wall = kWall)
      : handshake_(key, self, wall, kStated) {}

  v1::QueryRequest hello() {
    v1::QueryRequest r;
    *r.mutable_hello() = handshake_.hello(0).hello();
    return r;
  }
  // The proof for stated's challenge; empty (no proof set) when the challenge is refused.
  v1::QueryRequest proof(const v1::QueryResponse& challenge) {
    v1::QueryRequest r;
    EXPECT_TRUE(challenge.has_challenge());
    if (handshake_.onChallenge(challenge.challenge(), *r.mutable_proof())) r.clear_proof();
    return r;
  }

 private:
  auth::ClientHandshake handshake_;
};

v1::QueryRequest snapshotRequest(uint64_t frame) {
  v1::QueryRequest r;
  r.set_snapshot_frame(frame);
  return r;
}

class QueryGateTest : public ::testing::Test {
 protected:
  QueryGateTest() : key_(kKeyBytes), other_(kOtherKeyBytes) {
    access_.key = &key_;
    access_.wall_fingerprint = kWall;
    access_.renderer_ids = {0, 1, 2};
  }

  auth::StreamKey key_;
  auth::StreamKey other_;
  QueryAccess access_;
  v1::QueryResponse reply_;
};

TEST_F(QueryGateTest, AToolThatProvesTheKeyMayQuery) {
  QueryGate gate(access_);
  Client client(key_, {v1::Hello::TOOL, 0});
  auto d = gate.onRequest(client.hello(), reply_);
  ASSERT_EQ(d.action, Action::kReply);
  ASSERT_TRUE(reply_.has_challenge());
  EXPECT_EQ(reply_.challenge().role(), v1::Hello::STATED);
  EXPECT_FALSE(gate.authenticated());
  const v1::QueryRequest proof = client.proof(reply_);
  ASSERT_TRUE(proof.has_proof());  // stated proved the key to the client
  d = gate.onRequest(proof, reply_);
  ASSERT_EQ(d.action, Action::kReply);
  EXPECT_TRUE(reply_.authenticated());
  EXPECT_TRUE(gate.authenticated());
  EXPECT_EQ(gate.client(), (auth::Party{v1::Hello::TOOL, 0}));
  reply_.set_error("untouched");
  EXPECT_EQ(gate.onRequest(snapshotRequest(1), reply_).action, Action::kServe);
  EXPECT_EQ(reply_.error(), "untouched");  // serving leaves the reply alone
}

TEST_F(QueryGateTest, TheWallsRenderersMayQueryOtherPartiesMayNot) {
  {
    QueryGate gate(access_);
    Client renderer(key_, {v1::Hello::RENDERER, 2});
    ASSERT_EQ(gate.onRequest(renderer.hello(), reply_).action, Action::kReply);
    ASSERT_EQ(gate.onRequest(renderer.proof(reply_), reply_).action, Action::kReply);
    EXPECT_TRUE(gate.authenticated());
  }
  for (const auth::Party party :
       {auth::Party{v1::Hello::RENDERER, 3}, auth::Party{v1::Hello::COMPOSITOR, 0},
        auth::Party{v1::Hello::STATED, 0}}) {
    QueryGate gate(access_);
    Client client(key_, party);
    const auto d = gate.onRequest(client.hello(), reply_);
    EXPECT_EQ(d.action, Action::kReplyAndClose) << auth::partyName(party);
    ASSERT_TRUE(d.refusal);
    EXPECT_EQ(d.refusal->label, "role");
    EXPECT_NE(reply_.error().find(auth::partyName(party)), std::string::npos) << reply_.error();
  }
}

TEST_F(QueryGateTest, AQueryBeforeTheHandshakeIsRefused) {
  QueryGate gate(access_);
  const auto d = gate.onRequest(snapshotRequest(1), reply_);
  EXPECT_EQ(d.action, Action::kReplyAndClose);
  ASSERT_TRUE(d.refusal);
  EXPECT_EQ(d.refusal->label, "unauthenticated");
  EXPECT_EQ(reply_.error(), kAuthenticateFirst);
  // Half a handshake is not enough either.
  QueryGate half(access_);
  Client client(key_, {v1::Hello::TOOL, 0});
  ASSERT_EQ(half.onRequest(client.hello(), reply_).action, Action::kReply);
  v1::QueryRequest stats;
  stats.set_stats(true);
  EXPECT_EQ(half.onRequest(stats, reply_).refusal->label, "unauthenticated");
}

TEST_F(QueryGateTest, AWrongKeyIsRefusedOnBothSides) {
  // The client holds another key: its proof fails at stated.
  QueryGate gate(access_);
  Client wrong(other_, {v1::Hello::TOOL, 0});
  ASSERT_EQ(gate.onRequest(wrong.hello(), reply_).action, Action::kReply);
  v1::QueryRequest proof;
  proof.mutable_proof()->set_mac(std::string(32, '\0'));
  const auto d = gate.onRequest(proof, reply_);
  EXPECT_EQ(d.action, Action::kReplyAndClose);
  EXPECT_EQ(d.refusal->label, "bad_proof");
  EXPECT_FALSE(gate.authenticated());
  // The client checks stated first: a stated of another key fails the client's check.
  QueryGate fake(access_);
  ASSERT_EQ(fake.onRequest(wrong.hello(), reply_).action, Action::kReply);
  EXPECT_FALSE(wrong.proof(reply_).has_proof());
}

// A recorded handshake (hello and proof of an accepted stream) proves nothing on a new stream:
// stated's nonce is fresh.
TEST_F(QueryGateTest, AReplayedHandshakeIsRefused) {
  QueryGate first(access_);
  Client client(key_, {v1::Hello::TOOL, 0});
  const v1::QueryRequest hello = client.hello();
  ASSERT_EQ(first.onRequest(hello, reply_).action, Action::kReply);
  const v1::QueryRequest proof = client.proof(reply_);
  ASSERT_EQ(first.onRequest(proof, reply_).action, Action::kReply);
  ASSERT_TRUE(first.authenticated());

  QueryGate replayed(access_);
  ASSERT_EQ(replayed.onRequest(hello, reply_).action, Action::kReply);
  const auto d = replayed.onRequest(proof, reply_);
  EXPECT_EQ(d.action, Action::kReplyAndClose);
  EXPECT_EQ(d.refusal->label, "bad_proof");
  EXPECT_EQ(replayed.onRequest(snapshotRequest(1), reply_).refusal->label, "unauthenticated");
}

TEST_F(QueryGateTest, HandshakesOutOfTurnOrOfAnotherWallAreRefused) {
  {
    QueryGate gate(access_);
    v1::QueryRequest proof;
    proof.mutable_proof()->set_mac(std::string(32, '\0'));
    EXPECT_EQ(gate.onRequest(proof, reply_).refusal->label, "protocol");
  }
  {
    QueryGate gate(access_);
    Client client(key_, {v1::Hello::TOOL, 0});
    const v1::QueryRequest hello = client.hello();
    ASSERT_EQ(gate.onRequest(hello, reply_).action, Action::kReply);
    EXPECT_EQ(gate.onRequest(hello, reply_).refusal->label, "protocol");
  }
  {
    QueryGate gate(access_);
    Client client(key_, {v1::Hello::TOOL, 0}, kWall + 1);
    EXPECT_EQ(gate.onRequest(client.hello(), reply_).refusal->label, "wall");
  }
  {
    QueryGate gate(access_);
    Client client(key_, {v1::Hello::TOOL, 0});
    v1::QueryRequest hello = client.hello();
    hello.mutable_hello()->set_version(1);
    EXPECT_EQ(gate.onRequest(hello, reply_).refusal->label, "version");
  }
}

TEST_F(QueryGateTest, WithoutAKeyQueriesAreOpenAndAHelloIsRefused) {
  QueryAccess open;
  QueryGate gate(open);
  EXPECT_EQ(gate.onRequest(snapshotRequest(1), reply_).action, Action::kServe);
  Client client(key_, {v1::Hello::TOOL, 0});
  const auto d = gate.onRequest(client.hello(), reply_);
  EXPECT_EQ(d.action, Action::kReplyAndClose);
  EXPECT_EQ(d.refusal->label, "no_key");
  EXPECT_EQ(reply_.error(), kNoStreamKey);
}

TEST_F(QueryGateTest, OpenQueriesServeWithoutAHandshakeAndStillAnswerOne) {
  access_.require_key = false;
  QueryGate gate(access_);
  EXPECT_EQ(gate.onRequest(snapshotRequest(1), reply_).action, Action::kServe);
  QueryGate shaking(access_);
  Client client(key_, {v1::Hello::RENDERER, 1});
  ASSERT_EQ(shaking.onRequest(client.hello(), reply_).action, Action::kReply);
  ASSERT_EQ(shaking.onRequest(client.proof(reply_), reply_).action, Action::kReply);
  EXPECT_TRUE(shaking.authenticated());
}

}  // namespace
}  // namespace metawall::state
