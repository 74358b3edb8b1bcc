// Who drives what (docs/ARCHITECTURE.md "Roles"): of the devices in a snapshot, which one's gaze
// the fovea follows, which one turns and zooms the model, and which one's head the perspective is
// drawn from. A device says what it measures (HandheldPacket.carries: a handheld everything but a
// head, an eye tracker's bridge the gaze, a head tracker's the head); the wall file's roles say
// whom to prefer, with fallbacks when a device goes stale.
//
// Pure and deterministic: every renderer and metawall-ctl pick the same devices from the same
// snapshot and wall file. No I/O; thread-safe.
#pragma once

#include <cstdint>
#include <string_view>

#include "metawall/v1/snapshot.pb.h"
#include "metawall/v1/wall.pb.h"

namespace metawall::wall {

enum class Role { kGaze, kOrientation, kHead };

// "gaze", "orientation", "head".
std::string_view roleName(Role role);

// Most device ids a wall file may list for one role.
inline constexpr int kMaxRoleDevices = 16;

// Whether `packet` carries `role`: its carries bits (v1::Carries), where 0 is a handheld's
// gaze, axes and zoom.
bool carriesRole(const v1::HandheldPacket& packet, Role role);

// The device driving each role; nullptr where none does.
struct RoleDrivers {
  const v1::DeviceState* gaze = nullptr;
  const v1::DeviceState* orientation = nullptr;
  const v1::DeviceState* head = nullptr;
};

// For each role, the first live (not stale) device of the role's list in `roles` whose packet
// carries the role; an empty list stands for every device in id order. Where none of them is
// live, the gaze and the orientation keep the first such device that is stale (its last state),
// and the head has none (the wall's viewing position). The pointers point into `snapshot`.
// Precondition: snapshot.devices() ordered by id (as stated writes them).
RoleDrivers driversOf(const v1::Snapshot& snapshot, const v1::Roles& roles);
// Not of a temporary snapshot: the pointers would dangle at the end of the statement.
RoleDrivers driversOf(const v1::Snapshot&& snapshot, const v1::Roles& roles) = delete;

}  // namespace metawall::wall
