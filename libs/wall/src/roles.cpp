#include "metawall/wall/roles.h"

#include <algorithm>

namespace metawall::wall {
namespace {

uint32_t bitOf(Role role) {
  switch (role) {
    case Role::kGaze:
      return v1::CARRIES_GAZE;
    case Role::kOrientation:
      return v1::CARRIES_ORIENTATION;
    case Role::kHead:
      return v1::CARRIES_HEAD;
  }
  return 0;
}

const v1::DeviceState* findDevice(const v1::Snapshot& snapshot, uint32_t id) {
  const auto& devices = snapshot.devices();
  const auto it = std::lower_bound(
      devices.begin(), devices.end(), id,
      [](const v1::DeviceState& d, uint32_t wanted) { return d.device_id() < wanted; });
  return it != devices.end() && it->device_id() == id ? &*it : nullptr;
}

const v1::DeviceState* driverOf(const v1::Snapshot& snapshot,
                                const google::protobuf::RepeatedField<uint32_t>& preferred,
                                Role role) {
  const v1::DeviceState* stale = nullptr;
  const auto consider = [&](const v1::DeviceState* d) {
    if (d == nullptr || !carriesRole(d->packet(), role)) return false;
    if (!d->stale()) return true;
    if (stale == nullptr) stale = d;
    return false;
  };
  if (preferred.empty()) {
    for (const auto& d : snapshot.devices()) {
      if (consider(&d)) return &d;
    }
  } else {
    for (const uint32_t id : preferred) {
      const v1::DeviceState* d = findDevice(snapshot, id);
      if (consider(d)) return d;
    }
  }
  // A stale head is no head: the perspective goes back to the wall's viewing position rather
  // than staying where the viewer was when the tracker lost them.
  return role == Role::kHead ? nullptr : stale;
}

}  // namespace

std::string_view roleName(Role role) {
  switch (role) {
    case Role::kGaze:
      return "gaze";
    case Role::kOrientation:
      return "orientation";
    case Role::kHead:
      return "head";
  }
  return "?";
}

bool carriesRole(const v1::HandheldPacket& packet, Role role) {
  const uint32_t carries = packet.carries() == 0
                               ? uint32_t{v1::CARRIES_GAZE | v1::CARRIES_ORIENTATION}
                               : packet.carries();
  return (carries & bitOf(role)) != 0;
}

RoleDrivers driversOf(const v1::Snapshot& snapshot, const v1::Roles& roles) {
  return RoleDrivers{
      .gaze = driverOf(snapshot, roles.gaze(), Role::kGaze),
      .orientation = driverOf(snapshot, roles.orientation(), Role::kOrientation),
      .head = driverOf(snapshot, roles.head(), Role::kHead),
  };
}

}  // namespace metawall::wall
