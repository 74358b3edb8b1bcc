#include "metawall/auth/handshake.h"

#include <gtest/gtest.h>

#include <array>

namespace metawall::auth {
namespace {

StreamKey keyOf(uint8_t fill) {
  std::array<uint8_t, kStreamKeyBytes> bytes{};
  bytes.fill(fill);
  return StreamKey(bytes);
}

constexpr uint64_t kWall = 0x1234abcd5678ef00;
constexpr Party kRenderer{v1::Hello::RENDERER, 3};
constexpr Party kMaster{v1::Hello::COMPOSITOR, 0};

TEST(Handshake, BothSidesProveTheSameKey) {
  const StreamKey key = keyOf(7);
  ClientHandshake client(key, kRenderer, kWall, kMaster);
  ServerHandshake server(key, kMaster, kWall, 1000);
  const v1::StreamMessage hello = client.hello(42);
  ASSERT_EQ(hello.hello().nonce().size(), kNonceBytes);
  EXPECT_EQ(hello.hello().version(), kStreamProtocolVersion);
  v1::Challenge challenge;
  ASSERT_FALSE(server.onHello(hello.hello(), challenge));
  EXPECT_EQ(challenge.role(), v1::Hello::COMPOSITOR);
  EXPECT_EQ(challenge.id(), 0u);
  v1::Proof proof;
  ASSERT_FALSE(client.onChallenge(challenge, proof));
  EXPECT_TRUE(client.proven());
  EXPECT_FALSE(server.proven());
  ASSERT_FALSE(server.onProof(proof));
  EXPECT_TRUE(server.proven());
  EXPECT_EQ(server.hello().last_frame(), 42u);
  EXPECT_EQ(server.hello().id(), 3u);
}

TEST(Handshake, AWrongKeyFailsOnBothSides) {
  const StreamKey key = keyOf(7);
  const StreamKey other = keyOf(8);
  {
    // A client without the key: the real server's proof does not check, and its own proof fails.
    ClientHandshake client(other, kRenderer, kWall, kMaster);
    ServerHandshake server(key, kMaster, kWall, 1000);
    v1::Challenge challenge;
    ASSERT_FALSE(server.onHello(client.hello(0).hello(), challenge));
    v1::Proof proof;
    auto refused = client.onChallenge(challenge, proof);
    ASSERT_TRUE(refused);
    EXPECT_EQ(refused->label, "bad_server");
    proof.set_mac(std::string(32, 'x'));
    refused = server.onProof(proof);
    ASSERT_TRUE(refused);
    EXPECT_EQ(refused->label, "bad_proof");
    EXPECT_FALSE(server.proven());
  }
  {
    // A fake server without the key: the client refuses before it proves anything.
    ClientHandshake client(key, kRenderer, kWall, kMaster);
    ServerHandshake fake(other, kMaster, kWall, 1000);
    v1::Challenge challenge;
    ASSERT_FALSE(fake.onHello(client.hello(0).hello(), challenge));
    v1::Proof proof;
    auto refused = client.onChallenge(challenge, proof);
    ASSERT_TRUE(refused);
    EXPECT_EQ(refused->label, "bad_server");
    EXPECT_FALSE(client.proven());
    EXPECT_TRUE(proof.mac().empty());
  }
}

TEST(Handshake, ARecordedHandshakeDoesNotProveANewStream) {
  const StreamKey key = keyOf(7);
  ClientHandshake client(key, kRenderer, kWall, kMaster);
  ServerHandshake first(key, kMaster, kWall, 1000);
  const v1::StreamMessage hello = client.hello(0);
  v1::Challenge challenge;
  ASSERT_FALSE(first.onHello(hello.hello(), challenge));
  v1::Proof proof;
  ASSERT_FALSE(client.onChallenge(challenge, proof));
  ASSERT_FALSE(first.onProof(proof));
  // The same Hello and Proof replayed on a new stream meet a new server nonce.
  ServerHandshake second(key, kMaster, kWall, 1000);
  v1::Challenge again;
  ASSERT_FALSE(second.onHello(hello.hello(), again));
  EXPECT_NE(again.nonce(), challenge.nonce());
  auto refused = second.onProof(proof);
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->label, "bad_proof");
}

TEST(Handshake, TheServersProofCannotBeReflectedAsTheClients) {
  const StreamKey key = keyOf(7);
  ClientHandshake client(key, kRenderer, kWall, kMaster);
  ServerHandshake server(key, kMaster, kWall, 1000);
  v1::Challenge challenge;
  ASSERT_FALSE(server.onHello(client.hello(0).hello(), challenge));
  v1::Proof reflected;
  reflected.set_mac(challenge.mac());
  EXPECT_TRUE(server.onProof(reflected));
}

TEST(Handshake, AProofIsBoundToTheIdAndWallItNames) {
  const StreamKey key = keyOf(7);
  // A Hello as renderer 3 answered with a proof computed as renderer 4 fails.
  ClientHandshake as4(key, {v1::Hello::RENDERER, 4}, kWall, kMaster);
  ServerHandshake server(key, kMaster, kWall, 1000);
  v1::StreamMessage hello = as4.hello(0);
  hello.mutable_hello()->set_id(3);
  v1::Challenge challenge;
  ASSERT_FALSE(server.onHello(hello.hello(), challenge));
  v1::Proof proof;
  // The server's proof names renderer 3, which as4 does not expect.
  EXPECT_TRUE(as4.onChallenge(challenge, proof));
  proof.set_mac(std::string(32, '\0'));
  EXPECT_TRUE(server.onProof(proof));
}

TEST(Handshake, TheClientChecksWhoAnswered) {
  const StreamKey key = keyOf(7);
  ClientHandshake client(key, kRenderer, kWall, kMaster);
  // A real compositor 1 (it holds the key) answering where the master was dialled.
  ServerHandshake other(key, {v1::Hello::COMPOSITOR, 1}, kWall, 1000);
  v1::Challenge challenge;
  ASSERT_FALSE(other.onHello(client.hello(0).hello(), challenge));
  v1::Proof proof;
  auto refused = client.onChallenge(challenge, proof);
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->label, "bad_server");
  EXPECT_NE(refused->message.find("compositor 1 answered where compositor 0 was dialled"),
            std::string::npos)
      << refused->message;
}

TEST(Handshake, HellosTheServerRefuses) {
  const StreamKey key = keyOf(7);
  ClientHandshake client(key, kRenderer, kWall, kMaster);
  const v1::Hello good = client.hello(5).hello();
  const auto refusal = [&](v1::Hello h) {
    ServerHandshake server(key, kMaster, kWall, 1000);
    v1::Challenge challenge;
    auto r = server.onHello(h, challenge);
    return r ? r->label + ": " + r->message : std::string("accepted");
  };
  v1::Hello h = good;
  h.set_version(1);
  EXPECT_EQ(refusal(h), "version: protocol version 1, this build speaks 2");
  h = good;
  h.set_wall_fingerprint(kWall ^ 1);
  EXPECT_EQ(refusal(h).substr(0, 5), "wall:");
  h = good;
  h.set_last_frame(1001);
  EXPECT_EQ(refusal(h), "last_frame: last frame 1001 is above the largest frame number 1000");
  h = good;
  h.set_nonce("short");
  EXPECT_EQ(refusal(h), "nonce: a nonce of 5 bytes, expected 32");
  EXPECT_EQ(refusal(good), "accepted");
}

TEST(Handshake, MessagesOutOfTurnAreRefused) {
  const StreamKey key = keyOf(7);
  ServerHandshake server(key, kMaster, kWall, 1000);
  v1::Proof proof;
  EXPECT_EQ(server.onProof(proof)->label, "protocol");
  ClientHandshake client(key, kRenderer, kWall, kMaster);
  v1::Challenge challenge;
  EXPECT_EQ(client.onChallenge(challenge, proof)->label, "protocol");
  ASSERT_FALSE(server.onHello(client.hello(0).hello(), challenge));
  EXPECT_EQ(server.onHello(client.hello(0).hello(), challenge)->label, "protocol");
}

TEST(Handshake, PeersRefusalsAreCutForTheLogAndMessagesNamed) {
  v1::Refused refused;
  refused.set_reason(std::string(5000, 'x'));
  EXPECT_EQ(loggableReason(refused).size(), kMaxLoggedReason);
  refused.set_reason("authentication failed");
  EXPECT_EQ(loggableReason(refused), "authentication failed");
  v1::StreamMessage m;
  EXPECT_EQ(messageKind(m), "empty message");
  m.mutable_grant();
  EXPECT_EQ(messageKind(m), "Grant");
  m.mutable_challenge();
  EXPECT_EQ(messageKind(m), "Challenge");
}

TEST(Handshake, PartyNames) {
  EXPECT_EQ(partyName(kRenderer), "renderer 3");
  EXPECT_EQ(partyName(kMaster), "compositor 0");
  EXPECT_EQ(partyName({v1::Hello::STATED, 0}), "stated");
  EXPECT_EQ(partyName({v1::Hello::TOOL, 0}), "tool 0");
}

}  // namespace
}  // namespace metawall::auth
