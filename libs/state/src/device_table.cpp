#include "metawall/state/device_table.h"

#include <algorithm>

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

DropReason DeviceTable::offer(const v1::HandheldPacket& packet, std::span<const std::byte> body,
                              Source source, int64_t now_us, uint64_t wall_us) {
  Device* device = findOrAdd(packet.device_id());
  if (device == nullptr) return DropReason::kUnknownDevice;
  if (device->has_boot && packet.boot_id() == device->boot_id) {
    if (packet.sequence() <= device->newest_sequence) return DropReason::kReplayed;
  } else {
    const auto retired_end =
        device->retired_boots.begin() + static_cast<std::ptrdiff_t>(device->retired_count);
    if (std::find(device->retired_boots.begin(), retired_end, packet.boot_id()) != retired_end) {
      return DropReason::kReplayed;
    }
    if (device->has_boot) {
      // Retire the boot being left, forgetting the oldest when all slots are used.
      if (device->retired_count < kRetiredBoots) {
        device->retired_boots[device->retired_count++] = device->boot_id;
      } else {
        std::rotate(device->retired_boots.begin(), device->retired_boots.begin() + 1,
                    device->retired_boots.end());
        device->retired_boots.back() = device->boot_id;
      }
    }
    // A restarted handheld's old frame-locked packets belong to a script that is gone.
    device->pending.clear();
    device->has_boot = true;
    device->boot_id = packet.boot_id();
  }
  device->newest_sequence = packet.sequence();
  device->last_seen_us = now_us;
  device->source = source;
  if (packet.frame() > 0) {
    addPending(*device, packet, body, wall_us);
    return DropReason::kNone;
  }
  device->body.assign(reinterpret_cast<const char*>(body.data()), body.size());
  device->has_state = true;
  device->sequence = packet.sequence();
  device->arrival_wall_us = wall_us;
  return DropReason::kNone;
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
  if (pending.size() > options_.max_pending_per_device) pending.pop_front();
}

void DeviceTable::set(const v1::HandheldPacket& packet, Source source, int64_t now_us,
                      uint64_t wall_us) {
  Device* device = findOrAdd(packet.device_id());
  if (device == nullptr) return;
  packet.SerializeToString(&device->body);
  device->has_state = true;
  device->sequence = packet.sequence();
  device->arrival_wall_us = wall_us;
  device->last_seen_us = now_us;
  device->source = source;
}

void DeviceTable::applyPending(uint64_t frame) {
  for (Device* device : ordered_) {
    auto& pending = device->pending;
    if (pending.empty() || pending.front().frame > frame) continue;
    auto after = std::upper_bound(pending.begin(), pending.end(), frame,
                                  [](uint64_t f, const Device::Pending& p) { return f < p.frame; });
    auto& newest = *std::prev(after);
    device->body.swap(newest.body);
    device->has_state = true;
    device->sequence = newest.sequence;
    device->arrival_wall_us = newest.arrival_wall_us;
    pending.erase(pending.begin(), after);
  }
}

void DeviceTable::writeSnapshot(uint64_t frame, uint64_t latched_wall_us, int64_t now_us,
                                std::string& out) const {
  wire::appendVarintField(out, 1, frame);
  wire::appendVarintField(out, 2, latched_wall_us);
  const Device* primary = nullptr;
  const Device* primary_stale = nullptr;
  for (const Device* device : ordered_) {
    if (!device->has_state) continue;
    const bool stale = isStale(*device, now_us);
    if (stale) {
      if (primary_stale == nullptr) primary_stale = device;
    } else if (primary == nullptr) {
      primary = device;
    }
    scratch_.clear();
    wire::appendVarintField(scratch_, 1, device->id);
    wire::appendBytesField(scratch_, 2, device->body, /*always=*/true);
    wire::appendVarintField(scratch_, 3, device->arrival_wall_us);
    wire::appendVarintField(scratch_, 4, stale ? 1 : 0);
    wire::appendBytesField(scratch_, 5, sourceName(device->source));
    wire::appendBytesField(out, 3, scratch_, /*always=*/true);
  }
  if (primary == nullptr) primary = primary_stale;
  if (primary != nullptr) wire::appendVarintField(out, 4, primary->id);
}

DeviceTable::Counts DeviceTable::counts(int64_t now_us) const {
  Counts counts;
  for (const Device* device : ordered_) {
    if (isStale(*device, now_us)) {
      ++counts.stale;
    } else {
      ++counts.active;
    }
    counts.pending += device->pending.size();
  }
  return counts;
}

}  // namespace metawall::state
