#include "metawall/state/device_table.h"

#include <algorithm>
#include <limits>

#include "wire.h"

namespace metawall::state {

std::string_view sourceName(Source source) {
  return source == Source::kUsb ? "usb" : "udp";
}

DeviceTable::DeviceTable(DeviceTableOptions options) : options_(options) {
  options_.max_pending_per_device = std::max<size_t>(1, options_.max_pending_per_device);
}

DeviceTable::Device* DeviceTable::findOrAdd(uint32_t id) {
  if (auto it = by_id_.find(id); it != by_id_.end()) return it->second.get();
  if (by_id_.size() >= options_.max_devices) return nullptr;
  auto device = std::make_unique<Device>();
  device->id = id;
  Device* raw = device.get();
  by_id_.emplace(id, std::move(device));
  const auto at = std::lower_bound(ordered_.begin(), ordered_.end(), id,
                                   [](const Device* d, uint32_t v) { return d->id < v; });
  ordered_.insert(at, raw);
  return raw;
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
  Device* device = findOrAdd(packet.device_id());
  if (device == nullptr) return DropReason::kUnknownDevice;
  if (device->has_boot && packet.boot_id() == device->boot_id) {
    if (packet.sequence() <= device->newest_sequence) return DropReason::kReplayed;
  } else {
    // Another boot: a restart only when sent after everything accepted of the device so far.
    if (timed && device->has_boot && packet.send_time_us() <= device->newest_send_us) {
      return DropReason::kOldBoot;
    }
    // A restarted handheld's old frame-locked packets belong to a script that is gone.
    pending_total_ -= device->pending.size();
    device->pending.clear();
    device->applied_pending_sequence = 0;
    device->has_boot = true;
    device->boot_id = packet.boot_id();
  }
  device->newest_sequence = packet.sequence();
  device->newest_send_us = std::max(device->newest_send_us, packet.send_time_us());
  touch(*device, source, now_us);
  if (packet.frame() > 0) {
    addPending(*device, packet, body, wall_us);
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
}

void DeviceTable::addPending(Device& device, const v1::HandheldPacket& packet,
                             std::span<const std::byte> body, uint64_t wall_us) {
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
    same.sequence = packet.sequence();
    same.body.assign(bytes);
    same.arrival_wall_us = wall_us;
    return;
  }
  pending.insert(at, Device::Pending{frame, packet.sequence(), std::string(bytes), wall_us});
  ++pending_total_;
  if (pending.size() > options_.max_pending_per_device) {
    pending.pop_front();
    --pending_total_;
  }
}

void DeviceTable::set(const v1::HandheldPacket& packet, Source source, int64_t now_us,
                      uint64_t wall_us) {
  Device* device = findOrAdd(packet.device_id());
  if (device == nullptr) return;
  touch(*device, source, now_us);
  applyState(*device, packet.SerializeAsString(), packet.sequence(), wall_us);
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
    pending_total_ -= static_cast<size_t>(keep - pending.begin());
    pending.erase(pending.begin(), keep);
  }
}

inline size_t DeviceTable::entrySize(const Device& device, bool stale) {
  return device.encoded.size() + wire::varintFieldSize(4, stale ? 1 : 0) +
         wire::bytesFieldSize(5, sourceName(device.source).size());
}

void DeviceTable::writeEntry(const Device& device, bool stale, wire::RawWriter& w) {
  w.lengthPrefix(3, entrySize(device, stale));
  w.raw(device.encoded);
  w.varintField(4, stale ? 1 : 0);
  w.bytesField(5, sourceName(device.source));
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
                                std::string& out, uint32_t wrap_field) const {
  refreshBlock(now_us);
  const size_t snapshot_size =
      wire::varintFieldSize(1, frame) + wire::varintFieldSize(2, latched_wall_us) + block_.size() +
      (block_primary_ != nullptr ? wire::varintFieldSize(4, block_primary_->id) : 0);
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
