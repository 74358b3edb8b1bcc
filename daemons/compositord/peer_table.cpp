#include "peer_table.h"

#include <algorithm>
#include <chrono>
#include <utility>

#include <fmt/format.h>

#include "metawall/daemon/hello.h"
#include "metawall/pacing/frame_pacing.h"

namespace metawall::compositord {
namespace {

// A stream that has not said Hello by then is closed.
constexpr int64_t kHelloTimeoutUs = 5'000'000;

}  // namespace

core::Result<PeerId> checkHello(const v1::Hello& hello, const HelloPolicy& policy) {
  if (auto s = daemon::checkHello(hello, policy.wall_fingerprint, pacing::kMaxFrameNumber); !s) {
    return s.error();
  }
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
  return core::Error("Hello without a role");
}

PeerTable::PeerTable(net::EventLoop& loop, HelloPolicy policy, pixels::FragmentLimits limits,
                     CompositorMetrics& metrics, Events events)
    : policy_(std::move(policy)),
      limits_(limits),
      metrics_(metrics),
      events_(std::move(events)),
      erase_timer_(loop, [this] { eraseDead(); }) {}

std::map<uint32_t, uint64_t>& PeerTable::keysOf(PeerRole role) {
  return role == PeerRole::kRenderer ? renderer_keys_ : compositor_keys_;
}

std::string peerName(PeerId peer, const net::FramedConnection& stream) {
  return fmt::format("{} {} ({})", peer.role == PeerRole::kRenderer ? "renderer" : "compositor",
                     peer.id, stream.peer());
}

std::string PeerTable::nameOf(const Peer& peer) const {
  if (!peer.joined) return fmt::format("stream {}", peer.stream->peer());
  return peerName(peer.id, *peer.stream);
}

void PeerTable::accept(std::unique_ptr<net::FramedConnection> stream, int64_t now_us) {
  const uint64_t key = next_key_++;
  Peer& peer = peers_[key];
  peer.stream = std::move(stream);
  peer.accepted_us = now_us;
  net::FramedCallbacks cb;
  cb.on_message = [this, key](std::span<const std::byte> d) { onMessage(key, d); };
  cb.on_closed = [this, key](const net::StreamClosed& closed) { onClosed(key, closed); };
  peer.stream->setCallbacks(std::move(cb));
}

void PeerTable::onMessage(uint64_t key, std::span<const std::byte> data) {
  metrics_.bytes_in.inc(data.size() + net::kFrameHeaderBytes);
  auto it = peers_.find(key);
  if (it == peers_.end() || !it->second.stream->isOpen()) return;
  Peer& peer = it->second;
  if (!scratch_.ParseFromArray(data.data(), static_cast<int>(data.size()))) {
    drop(key, peer, "unparseable", fmt::format("unparseable message of {} bytes", data.size()));
    return;
  }
  if (!peer.joined) {
    if (!scratch_.has_hello()) {
      drop(key, peer, "no_hello", "the first message is not Hello");
      return;
    }
    onHello(key, peer, scratch_.hello());
    return;
  }
  if (peer.id.role == PeerRole::kRenderer) {
    if (!scratch_.has_fragment()) {
      drop(key, peer, "protocol", "a renderer sends only Fragments after Hello");
      return;
    }
    onFragment(key, peer, *scratch_.mutable_fragment(), data.size());
    return;
  }
  if (!scratch_.has_swap_ready() || scratch_.swap_ready().compositor_id() != peer.id.id) {
    drop(key, peer, "protocol", "a compositor sends only its own SwapReady after Hello");
    return;
  }
  if (events_.on_swap_ready) events_.on_swap_ready(peer.id.id, scratch_.swap_ready().frame());
}

void PeerTable::onHello(uint64_t key, Peer& peer, const v1::Hello& hello) {
  auto checked = checkHello(hello, policy_);
  if (!checked) {
    drop(key, peer, "bad_hello", checked.error().message());
    return;
  }
  const PeerId id = *checked;
  auto& keys = keysOf(id.role);
  // A restarted peer may come back before its old stream timed out: the new stream wins.
  if (auto old = keys.find(id.id); old != keys.end()) {
    auto old_peer = peers_.find(old->second);
    keys.erase(old);
    if (old_peer != peers_.end()) {
      metrics_.closed.with("replaced").inc();
      old_peer->second.stream->close("replaced by a new stream");
      old_peer->second.joined = false;
      eraseLater(old_peer->first);
    }
  }
  peer.joined = true;
  peer.id = id;
  keys[id.id] = key;
  MW_INFO("{} joined", nameOf(peer));
  if (events_.on_joined) events_.on_joined(id, hello.last_frame(), *peer.stream);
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

void PeerTable::onClosed(uint64_t key, const net::StreamClosed& closed) {
  auto it = peers_.find(key);
  if (it == peers_.end()) return;
  metrics_.closed.with(net::closeReasonName(closed.reason)).inc();
  if (closed.reason == net::CloseReason::kPeerClosed) {
    MW_INFO("{}: stream closed", nameOf(it->second));
  } else {
    bad_input_log_.log(core::LogLevel::kWarn,
                       fmt::format("{}: {}", nameOf(it->second), closed.detail));
  }
  forget(key, it->second);
}

// The stream object may be inside its own callback now, so it is destroyed from a timer.
void PeerTable::forget(uint64_t key, Peer& peer) {
  const bool was_joined = peer.joined;
  peer.joined = false;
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

void PeerTable::reapSilent(int64_t now_us) {
  for (auto& [key, peer] : peers_) {
    if (!peer.joined && peer.stream->isOpen() && now_us - peer.accepted_us > kHelloTimeoutUs) {
      drop(key, peer, "no_hello", "no Hello within 5 s");
    }
  }
}

void PeerTable::sendToAll(const v1::StreamMessage& message) {
  for (const auto& [key, peer] : peers_) {
    if (peer.joined && peer.stream->isOpen()) peer.stream->send(message);
  }
}

void PeerTable::sendToCompositors(const v1::StreamMessage& message) {
  for (const auto& [key, peer] : peers_) {
    if (peer.joined && peer.id.role == PeerRole::kCompositor && peer.stream->isOpen()) {
      peer.stream->send(message);
    }
  }
}

size_t PeerTable::pendingBytes() const {
  size_t pending = 0;
  for (const auto& [key, peer] : peers_) {
    if (peer.stream->isOpen()) pending += peer.stream->pendingBytes();
  }
  return pending;
}

}  // namespace metawall::compositord
