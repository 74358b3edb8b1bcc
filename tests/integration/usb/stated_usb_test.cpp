// End to end: metawall-stated as a real process under umockdev, reading an emulated boot mouse
// through libusb; its gaze is read back through stated's query endpoint (QueryClient and
// metawall-ctl) with source "usb".
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <chrono>
#include <csignal>
#include <fstream>
#include <optional>
#include <thread>

#include "compositord_harness.h"
#include "metawall/state/query_client.h"
#include "run_program.h"
#include "temp_dir.h"
#include "test_descriptors.h"
#include "usb_testbed.h"

namespace metawall::usb {
namespace {

using namespace std::chrono_literals;
using metawall::testing::binPath;
using metawall::testing::DaemonProcess;
using metawall::testing::runProgram;
using metawall::testing::TempDir;
using metawall::testing::TestWallSpec;
using metawall::testing::testWallText;
using metawall::testing::writeFile;
using testing::HidDeviceSpec;
using testing::UsbTestbed;

constexpr uint32_t kDevice = 42;

HidDeviceSpec mouse() {
  HidDeviceSpec s;
  s.vendor_id = 0x046d;
  s.product_id = 0xc077;
  s.boot_mouse = true;
  s.report_descriptor = testing::kRelativeMouseDescriptor;
  s.kernel_driver_bound = true;
  return s;
}

bool sleepingWait(const std::function<bool()>& condition, std::chrono::milliseconds timeout = 20s) {
  return UsbTestbed::waitFor(
      condition, [] { std::this_thread::sleep_for(10ms); }, timeout);
}

std::optional<std::string> queryAddress(const std::string& port_file) {
  auto ports = daemon::PortFile::read(port_file);
  return ports ? ports->get("query") : std::nullopt;
}

// The device's state in stated's current snapshot, if it has one.
std::optional<v1::DeviceState> deviceState(const std::string& query) {
  auto client = state::QueryClient::connect(query, 5000);
  if (!client) return std::nullopt;
  auto snapshot = client->current();
  if (!snapshot) return std::nullopt;
  for (const auto& d : snapshot->devices()) {
    if (d.device_id() == kDevice) return d;
  }
  return std::nullopt;
}

TEST(StatedUsb, MouseGazeShowsUpWithSourceUsb) {
  UsbTestbed bed;  // before stated starts: it inherits UMOCKDEV_DIR and the preload
  TempDir dir;
  const int first = bed.plug(mouse());

  // The default test wall: 3 x 3 tiles of 64 x 48, a 192 x 144 plane; 2 wall pixels per count.
  std::string wall = testWallText(TestWallSpec{});
  wall +=
      "stated { udp: \"127.0.0.1:0\" query: \"tcp:127.0.0.1:0\" }\n"
      "usb_pointers { vendor_id: 0x046d product_id: 0xc077 kind: RELATIVE_MOUSE device_id: 42 "
      "pixels_per_count: 2 }\n"
      "usb_pointers { vendor_id: 0x056a product_id: 0x0302 kind: ABSOLUTE_POINTER device_id: 43 "
      "}\n";
  const std::string wall_path = writeFile(dir.file("wall.textproto"), wall);
  DaemonProcess stated(
      {binPath("metawall-stated"), "--wall", wall_path, "--port-file", dir.file("ports")},
      dir.path() / "stated.log");
  std::optional<std::string> query;
  ASSERT_TRUE(sleepingWait([&] { return (query = queryAddress(dir.file("ports"))).has_value(); }))
      << stated.log();
  // stated opened the mouse: usbhid detached, boot protocol set, an interrupt URB in flight.
  ASSERT_TRUE(sleepingWait([&] { return bed.log(first).interrupt_in_flight == 1; }))
      << stated.log();
  EXPECT_EQ(bed.log(first).detaches, 1);
  EXPECT_EQ(bed.log(first).set_protocol_boot, 1);

  // Centre (96, 72); +24 counts x 2 px -> 144, -18 counts x 2 px -> 36: gaze (0.75, 0.25).
  bed.sendReport(first, {0x01, 24, static_cast<uint8_t>(-18)});
  std::optional<v1::DeviceState> d;
  ASSERT_TRUE(sleepingWait([&] {
    d = deviceState(*query);
    return d && d->packet().gaze_x() == 0.75f;
  })) << stated.log();
  EXPECT_EQ(d->source(), "usb");
  EXPECT_FLOAT_EQ(d->packet().gaze_y(), 0.25f);
  EXPECT_EQ(d->packet().buttons(), 1u);
  EXPECT_FALSE(d->stale());

  const auto ctl = runProgram({binPath("metawall-ctl"), "--query", *query, "state"}, 30);
  ASSERT_EQ(ctl.exit_code, 0) << ctl.err;
  EXPECT_NE(ctl.out.find("\"usb\""), std::string::npos) << ctl.out;
  EXPECT_NE(ctl.out.find("42"), std::string::npos) << ctl.out;

  // Unplug mid-transfer, then a replug at a new address: stated keeps serving and the new
  // mouse starts at the centre again.
  bed.unplug(first);
  ASSERT_TRUE(sleepingWait([&] { return stated.log().find("unplugged") != std::string::npos; }))
      << stated.log();
  const int second = bed.plug(mouse());
  ASSERT_TRUE(sleepingWait([&] { return bed.log(second).interrupt_in_flight == 1; }))
      << stated.log();
  bed.sendReport(second, {0x00, static_cast<uint8_t>(-12), 0});  // 96 - 24 = 72 -> 0.375
  ASSERT_TRUE(sleepingWait([&] {
    d = deviceState(*query);
    return d && d->packet().gaze_x() == 0.375f;
  })) << stated.log();
  EXPECT_FLOAT_EQ(d->packet().gaze_y(), 0.5f);
  EXPECT_TRUE(stated.running());
  EXPECT_EQ(stated.stop(SIGTERM, 10s), std::optional<int>(0)) << stated.log();
  // On exit stated released the interface and gave the kernel driver back.
  EXPECT_EQ(bed.log(second).releases, 1);
  EXPECT_EQ(bed.log(second).attaches, 1);
}

}  // namespace
}  // namespace metawall::usb

int main(int argc, char** argv) {
  metawall::usb::testing::reexecUnderUmockdev(argv);
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
