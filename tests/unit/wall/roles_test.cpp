#include "metawall/wall/roles.h"

#include <gtest/gtest.h>

namespace metawall::wall {
namespace {

// A snapshot's device: id, stale or live, what its packets carry (0: a handheld's).
v1::DeviceState device(uint32_t id, bool stale, uint32_t carries = 0) {
  v1::DeviceState d;
  d.set_device_id(id);
  d.set_stale(stale);
  d.mutable_packet()->set_device_id(id);
  d.mutable_packet()->set_carries(carries);
  return d;
}

v1::Snapshot snapshotOf(std::initializer_list<v1::DeviceState> devices) {
  v1::Snapshot s;
  for (const auto& d : devices) *s.add_devices() = d;
  return s;
}

uint32_t idOf(const v1::DeviceState* d) {
  return d == nullptr ? 0 : d->device_id();
}

TEST(Roles, AHandheldCarriesTheGazeAndTheOrientationButNoHead) {
  v1::HandheldPacket p;
  EXPECT_TRUE(carriesRole(p, Role::kGaze));
  EXPECT_TRUE(carriesRole(p, Role::kOrientation));
  EXPECT_FALSE(carriesRole(p, Role::kHead));
  p.set_carries(v1::CARRIES_HEAD);
  EXPECT_FALSE(carriesRole(p, Role::kGaze));
  EXPECT_TRUE(carriesRole(p, Role::kHead));
  EXPECT_EQ(roleName(Role::kOrientation), "orientation");
}

// Without roles in the wall file, handhelds drive as they always did: the lowest-numbered live
// device, else the lowest-numbered stale one.
TEST(Roles, WithoutRolesTheLowestLiveDeviceDrivesAsBefore) {
  const v1::Roles none;
  auto s = snapshotOf({device(1, true), device(3, false), device(5, false)});
  auto d = driversOf(s, none);
  EXPECT_EQ(idOf(d.gaze), 3u);
  EXPECT_EQ(idOf(d.orientation), 3u);
  EXPECT_EQ(d.head, nullptr);
  s = snapshotOf({device(1, true), device(3, true)});
  d = driversOf(s, none);
  EXPECT_EQ(idOf(d.gaze), 1u);
  EXPECT_EQ(idOf(d.orientation), 1u);
  const v1::Snapshot empty;
  EXPECT_EQ(driversOf(empty, none).gaze, nullptr);
}

// An eye tracker's bridge (gaze only), a handheld and a head tracker: each role goes to the one
// that measures it, whatever the ids.
TEST(Roles, EachRoleGoesToADeviceThatCarriesIt) {
  const v1::Roles none;
  const auto s = snapshotOf(
      {device(2, false, v1::CARRIES_HEAD), device(7, false), device(9, false, v1::CARRIES_GAZE)});
  const auto d = driversOf(s, none);
  EXPECT_EQ(idOf(d.gaze), 7u);  // the handheld has the lower id of the two gaze devices
  EXPECT_EQ(idOf(d.orientation), 7u);
  EXPECT_EQ(idOf(d.head), 2u);
}

// The wall prefers its eye tracker (device 9) for the gaze and falls back to the handheld
// (device 7) while the tracker has lost the eye; with both stale, the tracker's last gaze holds.
TEST(Roles, TheFirstLiveDeviceOfTheListDrivesWithFallbacks) {
  v1::Roles roles;
  roles.add_gaze(9);
  roles.add_gaze(7);
  roles.add_orientation(7);
  roles.add_head(2);
  // The drivers point into their snapshot, which outlives them here.
  const auto all_live = snapshotOf(
      {device(2, false, v1::CARRIES_HEAD), device(7, false), device(9, false, v1::CARRIES_GAZE)});
  auto d = driversOf(all_live, roles);
  EXPECT_EQ(idOf(d.gaze), 9u);
  EXPECT_EQ(idOf(d.orientation), 7u);
  EXPECT_EQ(idOf(d.head), 2u);

  const auto tracker_lost = snapshotOf(
      {device(2, false, v1::CARRIES_HEAD), device(7, false), device(9, true, v1::CARRIES_GAZE)});
  d = driversOf(tracker_lost, roles);
  EXPECT_EQ(idOf(d.gaze), 7u) << "the eye tracker lost: the handheld's gaze";

  const auto all_stale = snapshotOf(
      {device(2, true, v1::CARRIES_HEAD), device(7, true), device(9, true, v1::CARRIES_GAZE)});
  d = driversOf(all_stale, roles);
  EXPECT_EQ(idOf(d.gaze), 9u) << "none live: the first listed device's last gaze";
  EXPECT_EQ(idOf(d.orientation), 7u);
  EXPECT_EQ(d.head, nullptr) << "no live head: the wall's viewing position";
}

// A listed device that is not in the snapshot, or does not carry the role, is passed over;
// devices not on a list never drive that role.
TEST(Roles, OnlyListedDevicesThatCarryTheRoleDrive) {
  v1::Roles roles;
  roles.add_gaze(4);   // unknown
  roles.add_gaze(2);   // a head tracker: no gaze
  roles.add_head(20);  // unknown
  const auto snapshot = snapshotOf({device(1, false), device(2, false, v1::CARRIES_HEAD)});
  const auto d = driversOf(snapshot, roles);
  EXPECT_EQ(d.gaze, nullptr);
  EXPECT_EQ(idOf(d.orientation), 1u);  // an empty list: every device
  EXPECT_EQ(d.head, nullptr);
}

}  // namespace
}  // namespace metawall::wall
