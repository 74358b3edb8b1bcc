#include "peer_table.h"

#include <algorithm>
#include <chrono>
#include <utility>

#include <fmt/format.h>

#include "metawall/pacing/frame_pacing.h"

namespace metawall::compositord {
namespace {

// A stream that has not proved itself by then is closed.
constexpr int64_t kHandshakeTimeoutUs = 5'000'000;
// A refused stream is closed once its Refused has been written, or after this at the latest (a
// peer that does not read must not hold the stream open).
constexpr int64_t kRefusedFlushUs = 500'000;
}  // namespace

core::Result<PeerId> checkPeer(const v1::Hello& hello, const HelloPolicy& policy) {
  const uint32_t id = hello.id();
  if (hello.role() == v1::Hello::RENDERER) {
    if (!std::binary_search(policy.renderers.begin(), policy.renderers.end(), id)) {
      return core::Error(fmt::format("renderer {} is not expected here", id));
    }
    return PeerId{PeerRole::kRenderer, id};
  }
  if (hello.role() == v1::Hello::COMPOSITOR) {
    if (!policy.accepts_compositors) {
      return core::Error("only the master (compositor 0) accepts compositors");
    }
    if (id == 0 || id >= policy.compositors) {
      return core::Error(fmt::format("compositor {} is not one of 1..{}", id,
                                     static_cast<int64_t>(policy.compositors) - 1));
    }
    return PeerId{PeerRole::kCompositor, id};
  }
  if (hello.role() == v1::Hello::ROLE_UNSPECIFIED) return core::Error("Hello without a role");
  return core::Error(fmt::format("a compositor takes no streams from {}",
                                 auth::partyName({hello.role(), hello.id()})));
}

PeerTable::PeerTable(net::EventLoop& loop, const auth::StreamKey& key, uint32_t self_id,
                     HelloPolicy policy, pixels::FragmentLimits limits, CompositorMetrics& metrics,
                     Events events, size_t max_unproven)
    : key_(key),
      self_{v1::Hello::COMPOSITOR, self_id},
      policy_(std::move(policy)),
      limits_(limits),
      metrics_(metrics),
      events_(std::move(events)),
      max_unproven_(std::max<size_t>(1, max_unproven)),
      flush_timer_(loop, [this] { closeRefused(); }),
      erase_timer_(loop, [this] { eraseDead(); }) {}

std::map<uint32_t, uint64_t>& PeerTable::keysOf(PeerRole role) {
  return role == PeerRole::kRenderer ? renderer_keys_ : compositor_keys_;
}

std::string peerName(PeerId peer, const net::FramedConnection& stream) {
  return fmt::format("{} {} ({})", peer.role == PeerRole::kRenderer ? "renderer" : "compositor",
                     peer.id, stream.peer());
}

std::string PeerTable::nameOf(const Peer& peer) const {
  switch (peer.stage) {
    case Stage::kJoined:
      return peerName(peer.id, *peer.stream);
    case Stage::kProof:
      // Not proven: the name is only what the stream claims.
      return fmt::format("stream {} (says {} {})", peer.stream->peer(),
                         peer.id.role == PeerRole::kRenderer ? "renderer" : "compositor",
                         peer.id.id);
    default:
      return fmt::format("stream {}", peer.stream->peer());
  }
}

void PeerTable::accept(std::unique_ptr<net::FramedConnection> stream, int64_t now_us) {
  if (const size_t held = unproven(); held >= max_unproven_) {
    // Before anything is read or allocated for it: strangers must not crowd out the wall's own
    // peers (each held one is reaped within 5 s, making room).
    metrics_.refused.with("unproven_cap").inc();
    refused_log_.log(core::LogLevel::kWarn,
                     fmt::format("stream {}: refused at its accept: {} streams that have not "
                                 "proved themselves are held, the cap",
                                 stream->peer(), held));
    stream->close("too many unproven streams");
    return;
  }
  const uint64_t key = next_key_++;
  Peer& peer = peers_[key];
  peer.stream = std::move(stream);
  peer.accepted_us = now_us;
  peer.handshake.emplace(key_, self_, policy_.wall_fingerprint, pacing::kMaxFrameNumber);
  // Until the handshake is done, a message is at most a handshake message.
  peer.max_message_bytes = peer.stream->maxMessageBytes();
  peer.stream->setMaxMessageBytes(auth::kMaxHandshakeMessageBytes);
  net::FramedCallbacks cb;
  cb.on_message = [this, key](std::span<const std::byte> d) { onMessage(key, d); };
  cb.on_closed = [this, key](const net::StreamClosed& closed) { onClosed(key, closed); };
  peer.stream->setCallbacks(std::move(cb));
}

void PeerTable::onMessage(uint64_t key, std::span<const std::byte> data) {
  metrics_.bytes_received.inc(data.size() + net::kFrameHeaderBytes);
  auto it = peers_.find(key);
  if (it == peers_.end() || !it->second.stream->isOpen()) return;
  Peer& peer = it->second;
  // A refused stream is read only so that closing it later does not reset the connection under
  // its Refused (a socket closed with unread input sends RST, and the peer may lose the Refused).
  if (peer.stage == Stage::kClosing || peer.stage == Stage::kGone) return;
  if (!scratch_.ParseFromArray(data.data(), static_cast<int>(data.size()))) {
    drop(key, peer, "unparseable", fmt::format("unparseable message of {} bytes", data.size()));
    return;
  }
  if (peer.stage != Stage::kJoined && scratch_.has_refused()) {
    // The client found this compositor's Challenge wanting (another key, or not the compositor
    // it dialled). Nothing to answer: count it and close.
    metrics_.auth_failures.with("refused").inc();
    metrics_.closed.with("refused").inc();
    bad_input_log_.log(
        core::LogLevel::kWarn,
        fmt::format("{} refused us: {}", nameOf(peer), auth::loggableReason(scratch_.refused())));
    closeLater(peer);
    return;
  }
  if (peer.stage == Stage::kHello) {
    if (!scratch_.has_hello()) {
      refuse(peer, auth::Refusal{"protocol", "the first message is not Hello"});
      return;
    }
    onHello(peer, scratch_.hello());
    return;
  }
  if (peer.stage == Stage::kProof) {
    if (!scratch_.has_proof()) {
      refuse(peer, auth::Refusal{"protocol", "the answer to the Challenge is not Proof"});
      return;
    }
    onProof(key, peer, scratch_.proof());
    return;
  }
  if (peer.id.role == PeerRole::kRenderer) {
    if (!scratch_.has_fragment()) {
      drop(key, peer, "protocol", "a renderer sends only Fragments after the handshake");
      return;
    }
    onFragment(key, peer, *scratch_.mutable_fragment(), data.size());
    return;
  }
  if (!scratch_.has_swap_ready() || scratch_.swap_ready().compositor_id() != peer.id.id) {
    drop(key, peer, "protocol", "a compositor sends only its own SwapReady after the handshake");
    return;
  }
  if (events_.on_swap_ready) events_.on_swap_ready(peer.id.id, scratch_.swap_ready().frame());
}

void PeerTable::onHello(Peer& peer, const v1::Hello& hello) {
  v1::StreamMessage challenge;
  if (auto refusal = peer.handshake->onHello(hello, *challenge.mutable_challenge())) {
    refuse(peer, *refusal);
    return;
  }
  auto checked = checkPeer(hello, policy_);
  if (!checked) {
    refuse(peer, auth::Refusal{"unexpected_peer", checked.error().message()});
    return;
  }
  peer.id = *checked;
  peer.stage = Stage::kProof;
  peer.stream->send(challenge);
}

void PeerTable::onProof(uint64_t key, Peer& peer, const v1::Proof& proof) {
  if (auto refusal = peer.handshake->onProof(proof)) {
    refuse(peer, *refusal);
    return;
  }
  join(key, peer);
}

void PeerTable::join(uint64_t key, Peer& peer) {
  const PeerId id = peer.id;
  auto& keys = keysOf(id.role);
  // A restarted peer may come back before its old stream timed out: the new stream wins, now
  // that it has shown it holds the key (so a stranger cannot push a live peer off the wall).
  if (auto old = keys.find(id.id); old != keys.end()) {
    auto old_peer = peers_.find(old->second);
    keys.erase(old);
    if (old_peer != peers_.end()) {
      MW_WARN("{}: a new stream proved itself; it replaces the one from {}",
              peerName(id, *peer.stream), old_peer->second.stream->peer());
      metrics_.closed.with("replaced").inc();
      old_peer->second.stream->close("replaced by a new stream");
      old_peer->second.stage = Stage::kGone;
      eraseLater(old_peer->first);
    }
  }
  peer.stage = Stage::kJoined;
  peer.stream->setMaxMessageBytes(peer.max_message_bytes);
  keys[id.id] = key;
  MW_INFO("{} joined", nameOf(peer));
  const uint64_t last_frame = peer.handshake->hello().last_frame();
  // The handshake's part is done; its Hello is not needed any more.
  peer.handshake.reset();
  if (events_.on_joined) events_.on_joined(id, last_frame, *peer.stream);
}

void PeerTable::onFragment(uint64_t key, Peer& peer, v1::Fragment& fragment, size_t bytes) {
  if (fragment.renderer_id() != peer.id.id) {
    metrics_.dropped.with("bad_fragment").inc();
    drop(key, peer, "bad_fragment",
         fmt::format("fragment of renderer {} on renderer {}'s stream", fragment.renderer_id(),
                     peer.id.id));
    return;
  }
  if (auto valid = pixels::validateFragment(fragment, limits_); !valid) {
    metrics_.dropped.with("bad_fragment").inc();
    drop(key, peer, "bad_fragment",
         fmt::format("bad fragment of frame {}: {}", fragment.frame(), valid.error().message()));
    return;
  }
  if (events_.on_fragment) events_.on_fragment(fragment, bytes);
}

void PeerTable::drop(uint64_t key, Peer& peer, std::string_view label, std::string_view reason) {
  metrics_.closed.with(label).inc();
  bad_input_log_.log(core::LogLevel::kWarn,
                     fmt::format("{}: closing the stream: {}", nameOf(peer), reason));
  peer.stream->close(reason);
  forget(key, peer);
}

void PeerTable::refuse(Peer& peer, const auth::Refusal& refusal) {
  metrics_.auth_failures.with(refusal.label).inc();
  metrics_.closed.with(refusal.label).inc();
  bad_input_log_.log(
      core::LogLevel::kWarn,
      fmt::format("{}: handshake refused ({}): {}", nameOf(peer), refusal.label, refusal.message));
  peer.stream->send(auth::refusedMessage(refusal.message));
  closeLater(peer);
}

// Never joined, so nothing leaves; the stream stays in the table until closeRefused.
void PeerTable::closeLater(Peer& peer) {
  peer.stage = Stage::kClosing;
  peer.closing_since_us = net::nowUs();
  peer.handshake.reset();
  if (closing_++ == 0) flush_timer_.startPeriodic(std::chrono::milliseconds(2));
}

void PeerTable::closeRefused() {
  const int64_t now = net::nowUs();
  for (auto& [key, peer] : peers_) {
    if (peer.stage != Stage::kClosing) continue;
    if (peer.stream->isOpen() && peer.stream->pendingBytes() > 0 &&
        now - peer.closing_since_us < kRefusedFlushUs) {
      continue;
    }
    peer.stream->close("handshake refused");
    --closing_;
    forget(key, peer);
  }
  if (closing_ == 0) flush_timer_.stop();
}

void PeerTable::onClosed(uint64_t key, const net::StreamClosed& closed) {
  auto it = peers_.find(key);
  if (it == peers_.end()) return;
  Peer& peer = it->second;
  if (peer.stage == Stage::kClosing) {
    // Refused and counted already; the peer hung up first.
    --closing_;
    forget(key, peer);
    return;
  }
  metrics_.closed.with(net::closeReasonName(closed.reason)).inc();
  if (closed.reason == net::CloseReason::kPeerClosed) {
    MW_INFO("{}: stream closed", nameOf(peer));
  } else {
    bad_input_log_.log(core::LogLevel::kWarn, fmt::format("{}: {}", nameOf(peer), closed.detail));
  }
  forget(key, peer);
}

// The stream object may be inside its own callback now, so it is destroyed from a timer.
void PeerTable::forget(uint64_t key, Peer& peer) {
  const bool was_joined = peer.stage == Stage::kJoined;
  peer.stage = Stage::kGone;
  eraseLater(key);
  if (!was_joined) return;
  auto& keys = keysOf(peer.id.role);
  auto it = keys.find(peer.id.id);
  if (it == keys.end() || it->second != key) return;
  keys.erase(it);
  if (events_.on_left) events_.on_left(peer.id);
}

void PeerTable::eraseLater(uint64_t key) {
  dead_.push_back(key);
  erase_timer_.start(std::chrono::microseconds(0));
}

void PeerTable::eraseDead() {
  for (uint64_t key : dead_) peers_.erase(key);
  dead_.clear();
}

void PeerTable::reapUnproven(int64_t now_us) {
  for (auto& [key, peer] : peers_) {
    if ((peer.stage != Stage::kHello && peer.stage != Stage::kProof) || !peer.stream->isOpen() ||
        now_us - peer.accepted_us <= kHandshakeTimeoutUs) {
      continue;
    }
    if (peer.stage == Stage::kHello) {
      refuse(peer, auth::Refusal{"no_hello", "no Hello within 5 s"});
    } else {
      refuse(peer, auth::Refusal{"timeout", "no Proof within 5 s of the accept"});
    }
  }
}

void PeerTable::sendToAll(const v1::StreamMessage& message) {
  for (const auto& [key, peer] : peers_) {
    if (peer.stage == Stage::kJoined && peer.stream->isOpen()) peer.stream->send(message);
  }
}

void PeerTable::sendToCompositors(const v1::StreamMessage& message) {
  for (const auto& [key, peer] : peers_) {
    if (peer.stage == Stage::kJoined && peer.id.role == PeerRole::kCompositor &&
        peer.stream->isOpen()) {
      peer.stream->send(message);
    }
  }
}

void PeerTable::closePeer(PeerId peer, std::string_view label, std::string_view reason) {
  auto& keys = keysOf(peer.role);
  auto key = keys.find(peer.id);
  if (key == keys.end()) return;
  auto it = peers_.find(key->second);
  if (it == peers_.end() || it->second.stage != Stage::kJoined) return;
  drop(it->first, it->second, label, reason);
}

size_t PeerTable::unproven() const {
  size_t n = 0;
  for (const auto& [key, peer] : peers_) {
    const bool unproven =
        peer.stage == Stage::kHello || peer.stage == Stage::kProof || peer.stage == Stage::kClosing;
    if (unproven && peer.stream->isOpen()) ++n;
  }
  return n;
}

size_t PeerTable::pendingBytes() const {
  size_t pending = 0;
  for (const auto& [key, peer] : peers_) {
    if (peer.stream->isOpen()) pending += peer.stream->pendingBytes();
  }
  return pending;
}

}  // namespace metawall::compositord
