#include "metawall/state/device_table.h"

#include <algorithm>
#include <functional>
#include <iterator>
#include <limits>

#include "wire.h"

namespace metawall::state {

std::string_view sourceName(Source source) {
  return source == Source::kUsb ? "usb" : "udp";
}

std::string_view pendingDropName(PendingDrop reason) {
  switch (reason) {
    case PendingDrop::kDeviceCap:
      return "device_cap";
    case PendingDrop::kTotalCapStale:
      return "total_cap_stale";
    case PendingDrop::kTotalCapAhead:
      return "total_cap_ahead";
    case PendingDrop::kTooFarAhead:
      return "too_far_ahead";
    case PendingDrop::kEvicted:
      return "evicted";
    case PendingDrop::kNewBoot:
      return "new_boot";
    case PendingDrop::kCount:
      break;
  }
  return "unknown";
}

size_t maxSnapshotEntryBytes() {
  // Stale, source and clock offset as written by writeEntry: "udp" and "usb" are of one length,
  // and the offset's zigzag varint is at most 10 bytes (any int64).
  const size_t entry = wire::varintFieldSize(1, std::numeric_limits<uint32_t>::max()) +
                       wire::bytesFieldSize(2, kMaxDatagramBytes, true) +
                       wire::varintFieldSize(3, std::numeric_limits<uint64_t>::max()) +
                       wire::varintFieldSize(4, 1) +
                       wire::bytesFieldSize(5, sourceName(Source::kUdp).size()) +
                       wire::varintFieldSize(6, std::numeric_limits<uint64_t>::max());
  return wire::bytesFieldSize(3, entry, true);
}

size_t maxPredictedEntryBytes() {
  // Tag and length, device id, two floats, the longest movement name ("fixation", 8 bytes) and
  // a double.
  return 2 + (1 + 5) + 2 * (1 + 4) + (1 + 1 + 8) + (1 + 8);
}

size_t maxSnapshotBytes(size_t devices) {
  const size_t snapshot = wire::varintFieldSize(1, std::numeric_limits<uint64_t>::max()) +
                          wire::varintFieldSize(2, std::numeric_limits<uint64_t>::max()) +
                          devices * maxSnapshotEntryBytes() +
                          wire::varintFieldSize(4, std::numeric_limits<uint32_t>::max()) +
                          kMaxPredictedDevices * maxPredictedEntryBytes();
  return wire::bytesFieldSize(1, snapshot, true);  // QueryResponse.snapshot
}

DeviceTable::DeviceTable(DeviceTableOptions options) : options_(options) {
  options_.max_pending_per_device = std::max<size_t>(1, options_.max_pending_per_device);
  options_.max_pending_total = std::max<size_t>(1, options_.max_pending_total);
  options_.max_devices = std::max<size_t>(1, options_.max_devices);
}

DeviceTable::Device* DeviceTable::findOrAdd(uint32_t id, int64_t now_us) {
  if (auto it = by_id_.find(id); it != by_id_.end()) return it->second.get();
  if (by_id_.size() >= options_.max_devices) {
    // The device seen longest ago, if it is stale, makes room; a fresh one is never evicted,
    // so made-up ids cannot push out a live handheld.
    if (seen_first_ == nullptr || !isStale(*seen_first_, now_us)) return nullptr;
    evict(*seen_first_);
  }
  auto device = std::make_unique<Device>();
  device->id = id;
  device->last_seen_us = now_us;
  Device* raw = device.get();
  by_id_.emplace(id, std::move(device));
  const auto at = std::lower_bound(ordered_.begin(), ordered_.end(), id,
                                   [](const Device* d, uint32_t v) { return d->id < v; });
  ordered_.insert(at, raw);
  linkSeenLast(*raw);
  return raw;
}

void DeviceTable::unlinkSeen(Device& device) {
  (device.seen_before != nullptr ? device.seen_before->seen_after : seen_first_) =
      device.seen_after;
  (device.seen_after != nullptr ? device.seen_after->seen_before : seen_last_) = device.seen_before;
  device.seen_before = device.seen_after = nullptr;
}

void DeviceTable::linkSeenLast(Device& device) {
  device.seen_before = seen_last_;
  device.seen_after = nullptr;
  (seen_last_ != nullptr ? seen_last_->seen_after : seen_first_) = &device;
  seen_last_ = &device;
}

void DeviceTable::evict(Device& device) {
  erasePending(device, device.pending.begin(), device.pending.end(), PendingDrop::kEvicted);
  unlinkSeen(device);
  if (device.in_block) block_valid_ = false;  // its entry leaves the block
  const auto at = std::lower_bound(ordered_.begin(), ordered_.end(), device.id,
                                   [](const Device* d, uint32_t v) { return d->id < v; });
  ordered_.erase(at);
  ++evicted_;
  by_id_.erase(device.id);  // last: destroys the device
}

void DeviceTable::erasePending(Device& device, std::deque<Device::Pending>::iterator first,
                               std::deque<Device::Pending>::iterator last, PendingDrop why) {
  size_t bytes = 0;
  for (auto it = first; it != last; ++it) bytes += it->body.size();
  const auto n = static_cast<size_t>(last - first);
  pending_total_ -= n;
  pending_bytes_ -= bytes;
  if (why != PendingDrop::kCount) pending_dropped_[static_cast<size_t>(why)] += n;
  device.pending.erase(first, last);
}

const DeviceTable::Device* DeviceTable::find(uint32_t id) const {
  const auto it = by_id_.find(id);
  return it == by_id_.end() ? nullptr : it->second.get();
}

namespace {

// |a - b| > limit, without overflow for any two stamps.
bool fartherApart(uint64_t a, uint64_t b, int64_t limit) {
  const uint64_t apart = a > b ? a - b : b - a;
  return apart > static_cast<uint64_t>(limit);
}

}  // namespace

DropReason DeviceTable::offer(const v1::HandheldPacket& packet, std::span<const std::byte> body,
                              Source source, int64_t now_us, uint64_t wall_us) {
  const bool timed = options_.signed_times;
  // Before the device is looked up: a packet out of time costs no table entry.
  if (timed && options_.max_clock_skew_us > 0 &&
      fartherApart(packet.send_time_us(), wall_us, options_.max_clock_skew_us)) {
    return DropReason::kClockSkew;
  }
  // Before the device is looked up too: neither costs a table entry.
  if (body.size() > kMaxDatagramBytes) return DropReason::kOversized;
  const uint64_t frame = packet.frame();
  if (frame > 0 && newest_latched_ > 0 && frame > newest_latched_ &&
      frame - newest_latched_ > options_.max_frames_ahead) {
    return DropReason::kFrameTooFarAhead;
  }
  Device* device = findOrAdd(packet.device_id(), now_us);
  if (device == nullptr) return DropReason::kTooManyDevices;
  const int64_t offset_before = device->clock.offsetUs();  // as the device's entry shows it
  if (device->has_boot && packet.boot_id() == device->boot_id) {
    if (packet.sequence() <= device->newest_sequence) return DropReason::kReplayed;
  } else {
    // Another boot: a restart only when sent after everything accepted of the device so far.
    if (timed && device->has_boot && packet.send_time_us() <= device->newest_send_us) {
      return DropReason::kOldBoot;
    }
    // A restarted handheld's old frame-locked packets belong to a script that is gone, and its
    // clock may have been set anew.
    erasePending(*device, device->pending.begin(), device->pending.end(), PendingDrop::kNewBoot);
    device->clock.reset();
    device->applied_pending_sequence = 0;
    device->has_boot = true;
    device->boot_id = packet.boot_id();
  }
  device->newest_sequence = packet.sequence();
  device->newest_send_us = std::max(device->newest_send_us, packet.send_time_us());
  touch(*device, source, now_us);
  device->clock.add(packet.send_time_us(), wall_us);
  if (frame > 0) {
    addPending(*device, packet, body, now_us, wall_us);
    // The applied state stays; its entry shows the offset as of now.
    if (device->has_state && device->clock.offsetUs() != offset_before) rewriteEntry(*device);
    return DropReason::kNone;
  }
  applyState(*device, std::string_view(reinterpret_cast<const char*>(body.data()), body.size()),
             packet.sequence(), wall_us);
  return DropReason::kNone;
}

void DeviceTable::applyState(Device& device, std::string_view body, uint64_t sequence,
                             uint64_t wall_us) {
  const size_t size = wire::varintFieldSize(1, device.id) +
                      wire::bytesFieldSize(2, body.size(), /*always=*/true) +
                      wire::varintFieldSize(3, wall_us);
  device.encoded.resize(size);  // its capacity is kept from packet to packet
  wire::RawWriter w(device.encoded.data());
  w.varintField(1, device.id);
  w.lengthPrefix(2, body.size());
  device.body_offset = static_cast<uint32_t>(w.position() - device.encoded.data());
  device.body_size = static_cast<uint32_t>(body.size());
  w.raw(body);
  w.varintField(3, wall_us);
  device.has_state = true;
  device.sequence = sequence;
  device.arrival_wall_us = wall_us;
  rewriteEntry(device);
}

void DeviceTable::rewriteEntry(Device& device) {
  if (!block_valid_) return;
  if (!device.in_block ||
      wire::bytesFieldSize(3, entrySize(device, device.block_stale), true) != device.block_size) {
    block_valid_ = false;  // a new entry, or one of another size: the block is built anew
    return;
  }
  wire::RawWriter entry(block_.data() + device.block_offset);
  writeEntry(device, device.block_stale, entry);
}

void DeviceTable::touch(Device& device, Source source, int64_t now_us) {
  // A stale device comes back, or one changes source: its entry changes.
  if (device.in_block && (device.block_stale || device.source != source)) block_valid_ = false;
  device.last_seen_us = now_us;
  device.source = source;
  if (seen_last_ != &device) {
    unlinkSeen(device);
    linkSeenLast(device);
  }
}

void DeviceTable::addPending(Device& device, const v1::HandheldPacket& packet,
                             std::span<const std::byte> body, int64_t now_us, uint64_t wall_us) {
  const std::string_view bytes(reinterpret_cast<const char*>(body.data()), body.size());
  auto& pending = device.pending;
  const uint64_t frame = packet.frame();
  // Usually the newest frame, or the same frame again (a finished script re-sends its last row).
  auto at = pending.end();
  if (!pending.empty() && pending.back().frame > frame) {
    at = std::upper_bound(pending.begin(), pending.end(), frame,
                          [](uint64_t f, const Device::Pending& p) { return f < p.frame; });
  }
  if (at != pending.begin() && std::prev(at)->frame == frame) {
    auto& same = *std::prev(at);
    pending_bytes_ += bytes.size();
    pending_bytes_ -= same.body.size();
    same.sequence = packet.sequence();
    same.body.assign(bytes);
    same.arrival_wall_us = wall_us;
    return;
  }
  pending.insert(at, Device::Pending{frame, packet.sequence(), std::string(bytes), wall_us});
  ++pending_total_;
  pending_bytes_ += bytes.size();
  pending_frame_bound_ = std::max(pending_frame_bound_, frame);
  if (pending.size() > options_.max_pending_per_device) {
    // The frames the wall reaches last go first (the new packet itself when it is the furthest).
    erasePending(device, std::prev(pending.end()), pending.end(), PendingDrop::kDeviceCap);
  }
  if (pending_total_ > options_.max_pending_total) shedPending(now_us);
}

void DeviceTable::shedPending(int64_t now_us) {
  const size_t keep = options_.max_pending_total - options_.max_pending_total / 8;
  const auto excess = [&] { return pending_total_ > keep ? pending_total_ - keep : 0; };
  // A stale device's packets first: a handheld that stopped sending (or a sender that made up
  // devices and left) loses what no live handheld needs.
  dropFurthestAhead(
      excess(), [&](const Device& d) { return isStale(d, now_us); }, PendingDrop::kTotalCapStale);
  dropFurthestAhead(
      excess(), [](const Device&) { return true; }, PendingDrop::kTotalCapAhead);
}

template <class Which>
void DeviceTable::dropFurthestAhead(size_t count, Which which, PendingDrop why) {
  if (count == 0) return;
  shed_frames_.clear();
  for (const Device* device : ordered_) {
    if (device->pending.empty() || !which(*device)) continue;
    for (const auto& p : device->pending) shed_frames_.push_back(p.frame);
  }
  if (shed_frames_.empty()) return;
  // Drop every frame above `threshold`, and frames at it while `ties` last (a device holds one
  // packet per frame, so each device has at most one at the threshold, its last after the
  // ones above are gone).
  // Threshold 0 drops them all (pending frames are >= 1).
  uint64_t threshold = 0;
  size_t ties = 0;
  if (count < shed_frames_.size()) {
    const auto nth = shed_frames_.begin() + static_cast<std::ptrdiff_t>(count - 1);
    std::nth_element(shed_frames_.begin(), nth, shed_frames_.end(), std::greater<>());
    threshold = *nth;
    const auto above = static_cast<size_t>(std::count_if(
        shed_frames_.begin(), shed_frames_.end(), [&](uint64_t f) { return f > threshold; }));
    ties = count - above;
  }
  for (Device* device : ordered_) {
    auto& pending = device->pending;
    if (pending.empty() || !which(*device)) continue;
    auto from = std::upper_bound(pending.begin(), pending.end(), threshold,
                                 [](uint64_t v, const Device::Pending& p) { return v < p.frame; });
    if (ties > 0 && from != pending.begin() && std::prev(from)->frame == threshold) {
      --from;
      --ties;
    }
    erasePending(*device, from, pending.end(), why);
  }
  shed_frames_.clear();
}

void DeviceTable::setNewestLatched(uint64_t frame) {
  newest_latched_ = frame;
  if (frame == 0 || pending_total_ == 0) return;
  const uint64_t limit = frame > std::numeric_limits<uint64_t>::max() - options_.max_frames_ahead
                             ? std::numeric_limits<uint64_t>::max()
                             : frame + options_.max_frames_ahead;
  if (pending_frame_bound_ <= limit) return;
  uint64_t bound = 0;
  for (Device* device : ordered_) {
    auto& pending = device->pending;
    if (pending.empty()) continue;
    auto from = std::upper_bound(pending.begin(), pending.end(), limit,
                                 [](uint64_t v, const Device::Pending& p) { return v < p.frame; });
    erasePending(*device, from, pending.end(), PendingDrop::kTooFarAhead);
    if (!pending.empty()) bound = std::max(bound, pending.back().frame);
  }
  pending_frame_bound_ = bound;
}

bool DeviceTable::set(const v1::HandheldPacket& packet, Source source, int64_t now_us,
                      uint64_t wall_us) {
  Device* device = findOrAdd(packet.device_id(), now_us);
  if (device == nullptr) return false;
  touch(*device, source, now_us);
  // Its send time is stated's own clock (a USB pointer's report): no device clock to place.
  device->clock.reset();
  applyState(*device, packet.SerializeAsString(), packet.sequence(), wall_us);
  return true;
}

void DeviceTable::applyPending(uint64_t frame, uint64_t floor) {
  if (pending_total_ == 0) return;  // no frame-locked handheld: nothing to look through
  const auto after = [](std::deque<Device::Pending>& pending, uint64_t f) {
    return std::upper_bound(pending.begin(), pending.end(), f,
                            [](uint64_t v, const Device::Pending& p) { return v < p.frame; });
  };
  for (Device* device : ordered_) {
    auto& pending = device->pending;
    if (pending.empty() || pending.front().frame > frame) continue;
    const auto& chosen = *std::prev(after(pending, frame));
    // Latching frames in order chooses the same packet for many frames: applied once.
    if (chosen.sequence != device->applied_pending_sequence) {
      applyState(*device, chosen.body, chosen.sequence, chosen.arrival_wall_us);
      device->applied_pending_sequence = chosen.sequence;
    }
    // Of the packets at or below the floor only the newest can still be chosen (by the frames
    // from the floor on up to the next packet's frame).
    auto keep = after(pending, std::min(floor, frame));
    if (keep == pending.begin()) continue;
    --keep;
    erasePending(*device, pending.begin(), keep, PendingDrop::kCount);
  }
}

inline size_t DeviceTable::entrySize(const Device& device, bool stale) {
  return device.encoded.size() + wire::varintFieldSize(4, stale ? 1 : 0) +
         wire::bytesFieldSize(5, sourceName(device.source).size()) +
         wire::varintFieldSize(6, wire::zigzag(device.clock.offsetUs()));
}

void DeviceTable::writeEntry(const Device& device, bool stale, wire::RawWriter& w) {
  w.lengthPrefix(3, entrySize(device, stale));
  w.raw(device.encoded);
  w.varintField(4, stale ? 1 : 0);
  w.bytesField(5, sourceName(device.source));
  w.varintField(6, wire::zigzag(device.clock.offsetUs()));
}

// When the block's staleness must be checked again: once its oldest fresh device (last seen
// at `oldest_fresh`, max() for none) can have gone stale.
int64_t DeviceTable::staleCheckAfter(int64_t oldest_fresh) const {
  return oldest_fresh == std::numeric_limits<int64_t>::max()
             ? oldest_fresh
             : oldest_fresh + options_.stale_after_us;
}

void DeviceTable::refreshBlock(int64_t now_us) const {
  if (block_valid_ && now_us > stale_check_after_us_) {
    // A fresh device may have gone stale since the last check.
    int64_t oldest_fresh = std::numeric_limits<int64_t>::max();
    for (const Device* device : ordered_) {
      if (!device->in_block) continue;
      const bool stale = isStale(*device, now_us);
      if (stale != device->block_stale) {
        block_valid_ = false;
        break;
      }
      if (!stale) oldest_fresh = std::min(oldest_fresh, device->last_seen_us);
    }
    if (block_valid_) stale_check_after_us_ = staleCheckAfter(oldest_fresh);
  }
  if (block_valid_) return;
  // Built anew: sizes and offsets first, then every entry written once.
  const Device* primary = nullptr;
  const Device* primary_stale = nullptr;
  int64_t oldest_fresh = std::numeric_limits<int64_t>::max();
  size_t total = 0;
  for (Device* device : ordered_) {
    device->in_block = device->has_state;
    if (!device->has_state) continue;
    const bool stale = isStale(*device, now_us);
    if (stale) {
      if (primary_stale == nullptr) primary_stale = device;
    } else {
      if (primary == nullptr) primary = device;
      oldest_fresh = std::min(oldest_fresh, device->last_seen_us);
    }
    device->block_stale = stale;
    device->block_offset = static_cast<uint32_t>(total);
    device->block_size =
        static_cast<uint32_t>(wire::bytesFieldSize(3, entrySize(*device, stale), true));
    total += device->block_size;
  }
  block_.resize(total);
  wire::RawWriter w(block_.data());
  for (const Device* device : ordered_) {
    if (device->in_block) writeEntry(*device, device->block_stale, w);
  }
  block_primary_ = primary != nullptr ? primary : primary_stale;
  stale_check_after_us_ = staleCheckAfter(oldest_fresh);
  block_valid_ = true;
}

void DeviceTable::writeSnapshot(uint64_t frame, uint64_t latched_wall_us, int64_t now_us,
                                std::string& out, uint32_t wrap_field,
                                std::string_view extra) const {
  refreshBlock(now_us);
  const size_t snapshot_size =
      wire::varintFieldSize(1, frame) + wire::varintFieldSize(2, latched_wall_us) + block_.size() +
      (block_primary_ != nullptr ? wire::varintFieldSize(4, block_primary_->id) : 0) + extra.size();
  const size_t total =
      wrap_field == 0 ? snapshot_size : wire::bytesFieldSize(wrap_field, snapshot_size, true);
  const size_t at = out.size();
  out.resize(at + total);
  wire::RawWriter w(out.data() + at);
  if (wrap_field != 0) w.lengthPrefix(wrap_field, snapshot_size);
  w.varintField(1, frame);
  w.varintField(2, latched_wall_us);
  w.raw(block_);
  if (block_primary_ != nullptr) w.varintField(4, block_primary_->id);
  w.raw(extra);
}

DeviceTable::Counts DeviceTable::counts(int64_t now_us) const {
  Counts counts;
  counts.pending = pending_total_;
  for (const Device* device : ordered_) {
    if (isStale(*device, now_us)) {
      ++counts.stale;
    } else {
      ++counts.active;
    }
  }
  return counts;
}

}  // namespace metawall::state
