// PointerService on the real libusb against USB HID devices emulated by umockdev.
#include <gtest/gtest.h>

#include <chrono>
#include <vector>

#include "metawall/net/event_loop.h"
#include "metawall/usb/pointer_service.h"
#include "test_descriptors.h"
#include "usb_testbed.h"

namespace metawall::usb {
namespace {

using namespace std::chrono_literals;
using testing::HidDeviceSpec;
using testing::UsbTestbed;

constexpr uint16_t kMouseVid = 0x046d, kMousePid = 0xc077;
constexpr uint16_t kTabletVid = 0x056a, kTabletPid = 0x0302;

HidDeviceSpec bootMouse() {
  HidDeviceSpec s;
  s.vendor_id = kMouseVid;
  s.product_id = kMousePid;
  s.boot_mouse = true;
  s.report_descriptor = testing::kRelativeMouseDescriptor;
  return s;
}

HidDeviceSpec penTablet() {
  HidDeviceSpec s;
  s.vendor_id = kTabletVid;
  s.product_id = kTabletPid;
  s.boot_mouse = false;
  s.report_descriptor = testing::kPenTabletDescriptor;
  s.max_packet = 16;
  s.kernel_driver_bound = true;
  return s;
}

v1::UsbPointer pointer(uint16_t vid, uint16_t pid, v1::UsbPointer::Kind kind, uint32_t id,
                       double ppc = 0) {
  v1::UsbPointer p;
  p.set_vendor_id(vid);
  p.set_product_id(pid);
  p.set_kind(kind);
  p.set_device_id(id);
  p.set_pixels_per_count(ppc);
  return p;
}

// 2 x 2 tiles of 100 x 50: a 200 x 100 plane.
wall::WallGeometry testWall() {
  wall::WallGeometry g;
  g.columns = 2;
  g.rows = 2;
  g.tile_width_px = 100;
  g.tile_height_px = 50;
  g.width_m = 2;
  g.height_m = 1;
  g.viewer_distance_m = 2;
  return g;
}

// kRescan: re-enumerate from a loop timer instead of libusb hotplug. Every test runs in both modes.
template <bool kRescan>
class PointerFixture : public ::testing::Test {
 public:
  void start(std::vector<v1::UsbPointer> pointers) {
    pointers_ = std::move(pointers);
    PointerCallbacks callbacks;
    callbacks.on_update = [this](const PointerUpdate& u) { updates_.push_back(u); };
    callbacks.on_presence = [this](uint32_t id, bool present) {
      presence_.emplace_back(id, present);
    };
    PointerService::Options options;
    options.force_rescan = kRescan;
    options.rescan_period = 50ms;
    auto s = PointerService::start(loop_, pointers_, testWall(), callbacks, options);
    ASSERT_TRUE(s.ok()) << s.error().message();
    service_ = std::move(*s);
  }
  void pump() { loop_.runFor(5ms); }
  bool waitFor(const std::function<bool()>& condition) {
    return UsbTestbed::waitFor(condition, [this] { pump(); });
  }
  bool waitForUpdates(size_t n) {
    return waitFor([&] { return updates_.size() >= n; });
  }
  bool present(uint32_t id) {
    auto ids = service_->presentDevices();
    return std::find(ids.begin(), ids.end(), id) != ids.end();
  }

  net::EventLoop loop_;
  UsbTestbed bed_;
  std::vector<v1::UsbPointer> pointers_;
  std::vector<PointerUpdate> updates_;
  std::vector<std::pair<uint32_t, bool>> presence_;
  std::unique_ptr<PointerService> service_;
};

using HotplugPointers = PointerFixture<false>;
using RescanPointers = PointerFixture<true>;

// Defines test `name` once per mode; the body sees the fixture as `t`.
#define POINTER_TEST(name)                     \
  template <bool kRescan>                      \
  void name##Body(PointerFixture<kRescan>& t); \
  TEST_F(HotplugPointers, name) {              \
    name##Body(*this);                         \
  }                                            \
  TEST_F(RescanPointers, name) {               \
    name##Body(*this);                         \
  }                                            \
  template <bool kRescan>                      \
  void name##Body(PointerFixture<kRescan>& t)

POINTER_TEST(OpensAConfiguredBootMouseAndSetsBootProtocol) {
  const int mouse = t.bed_.plug(bootMouse());
  t.start({pointer(kMouseVid, kMousePid, v1::UsbPointer::RELATIVE_MOUSE, 7)});
  ASSERT_TRUE(t.waitFor([&] { return t.present(7); }));
  ASSERT_TRUE(t.waitFor([&] { return t.bed_.log(mouse).interrupt_in_flight == 1; }));
  const auto log = t.bed_.log(mouse);
  EXPECT_EQ(log.claims, 1);
  EXPECT_EQ(log.set_protocol_boot, 1);
  EXPECT_EQ(log.report_descriptor_reads, 0);
  EXPECT_EQ(log.detaches, 0) << "no kernel driver was bound";
  ASSERT_EQ(t.presence_.size(), 1u);
  EXPECT_EQ(t.presence_[0], std::make_pair(7u, true));
  EXPECT_EQ(t.service_->counters().arrivals, 1u);
}

POINTER_TEST(StreamOfMouseReportsMovesTheGaze) {
  const int mouse = t.bed_.plug(bootMouse());
  t.start({pointer(kMouseVid, kMousePid, v1::UsbPointer::RELATIVE_MOUSE, 7, 2.0)});
  ASSERT_TRUE(t.waitFor([&] { return t.present(7); }));
  // Centre (100, 50); 2 wall pixels per count.
  t.bed_.sendReport(mouse, {0x00, 10, 0});           // (120, 50)
  t.bed_.sendReport(mouse, {0x01, 0xFB, 0x05});      // (110, 60), left button
  t.bed_.sendReport(mouse, {0x02, 127, 127, 0x01});  // clamped to (200, 100), wheel ignored
  t.bed_.sendReport(mouse, {0x00, 0x81, 0x00});      // (-254 px) -> (0, 100)
  ASSERT_TRUE(t.waitForUpdates(4));
  ASSERT_EQ(t.updates_.size(), 4u);
  EXPECT_EQ(t.updates_[0].device_id, 7u);
  EXPECT_DOUBLE_EQ(t.updates_[0].gaze_x, 0.6);
  EXPECT_DOUBLE_EQ(t.updates_[0].gaze_y, 0.5);
  EXPECT_EQ(t.updates_[0].buttons, 0u);
  EXPECT_DOUBLE_EQ(t.updates_[1].gaze_x, 0.55);
  EXPECT_DOUBLE_EQ(t.updates_[1].gaze_y, 0.6);
  EXPECT_EQ(t.updates_[1].buttons, 1u);
  EXPECT_DOUBLE_EQ(t.updates_[2].gaze_x, 1.0);
  EXPECT_DOUBLE_EQ(t.updates_[2].gaze_y, 1.0);
  EXPECT_EQ(t.updates_[2].buttons, 2u);
  EXPECT_DOUBLE_EQ(t.updates_[3].gaze_x, 0.0);
  EXPECT_DOUBLE_EQ(t.updates_[3].gaze_y, 1.0);
  EXPECT_GT(t.updates_[3].time_us, 1600000000ull * 1000000ull);
  EXPECT_EQ(t.service_->counters().reports, 4u);
  // The transfer is resubmitted after every report.
  EXPECT_TRUE(t.waitFor([&] { return t.bed_.log(mouse).interrupt_in_flight == 1; }));
  EXPECT_EQ(t.bed_.log(mouse).interrupt_submits, 5);
}

POINTER_TEST(ShortReportsAreCountedAndTheStreamGoesOn) {
  const int mouse = t.bed_.plug(bootMouse());
  t.start({pointer(kMouseVid, kMousePid, v1::UsbPointer::RELATIVE_MOUSE, 7)});
  ASSERT_TRUE(t.waitFor([&] { return t.present(7); }));
  t.bed_.sendReport(mouse, {0x00, 0x05});
  t.bed_.sendReport(mouse, {});
  t.bed_.sendReport(mouse, {0x00, 0x02, 0x03});
  ASSERT_TRUE(t.waitForUpdates(1));
  EXPECT_EQ(t.service_->counters().malformed_reports, 2u);
  EXPECT_EQ(t.service_->counters().reports, 1u);
  EXPECT_DOUBLE_EQ(t.updates_[0].gaze_x, 102.0 / 200.0);
  EXPECT_DOUBLE_EQ(t.updates_[0].gaze_y, 53.0 / 100.0);
}

POINTER_TEST(AbsoluteTabletLayoutComesFromItsReportDescriptor) {
  const int tablet = t.bed_.plug(penTablet());
  t.start({pointer(kTabletVid, kTabletPid, v1::UsbPointer::ABSOLUTE_POINTER, 3)});
  ASSERT_TRUE(t.waitFor([&] { return t.present(3); }));
  auto log = t.bed_.log(tablet);
  EXPECT_EQ(log.report_descriptor_reads, 1);
  EXPECT_EQ(log.set_protocol_boot, 0);
  EXPECT_EQ(log.detaches, 1) << "usbhid was bound and must be detached";
  t.bed_.sendReport(tablet, {0x01, 0x01, 0x05, 0x05});  // report 1 (relative mouse): skipped
  t.bed_.sendReport(tablet, {0x02, 0x01, 0x88, 0x13, 0x28, 0x23, 0x00, 0x00});  // 5000, 9000
  t.bed_.sendReport(tablet, {0x02, 0x00, 0x20, 0x4E, 0x00, 0x00, 0x00, 0x00});  // 20000, 0
  t.bed_.sendReport(tablet, {0x02, 0x00, 0x20});                                // short
  ASSERT_TRUE(t.waitForUpdates(2));
  ASSERT_TRUE(t.waitFor([&] { return t.service_->counters().malformed_reports == 1; }));
  ASSERT_EQ(t.updates_.size(), 2u);
  EXPECT_EQ(t.updates_[0].device_id, 3u);
  EXPECT_DOUBLE_EQ(t.updates_[0].gaze_x, 0.25);
  EXPECT_DOUBLE_EQ(t.updates_[0].gaze_y, 0.75);
  EXPECT_EQ(t.updates_[0].buttons, 1u);
  EXPECT_DOUBLE_EQ(t.updates_[1].gaze_x, 1.0);
  EXPECT_DOUBLE_EQ(t.updates_[1].gaze_y, 0.0);
  EXPECT_EQ(t.updates_[1].buttons, 0u);
  t.service_.reset();  // releases the interface and gives the kernel driver back
  log = t.bed_.log(tablet);
  EXPECT_EQ(log.releases, 1);
  EXPECT_EQ(log.attaches, 1);
  EXPECT_EQ(log.discards, 1);
}

POINTER_TEST(DeviceWithOtherVidPidIsIgnored) {
  const int other = t.bed_.plug(bootMouse());
  t.start({pointer(kMouseVid, 0x1234, v1::UsbPointer::RELATIVE_MOUSE, 7)});
  for (int i = 0; i < 40; ++i) t.pump();  // 200 ms: several rescans in that mode
  EXPECT_TRUE(t.service_->presentDevices().empty());
  EXPECT_EQ(t.bed_.log(other).claims, 0);
  EXPECT_EQ(t.service_->counters().arrivals, 0u);
  EXPECT_TRUE(t.presence_.empty());
}

POINTER_TEST(UnplugAndReplugStopAndRestartTransfers) {
  const int first = t.bed_.plug(bootMouse());
  t.start({pointer(kMouseVid, kMousePid, v1::UsbPointer::RELATIVE_MOUSE, 7)});
  ASSERT_TRUE(t.waitFor([&] { return t.present(7); }));
  t.bed_.sendReport(first, {0x00, 20, 0});
  ASSERT_TRUE(t.waitForUpdates(1));
  EXPECT_DOUBLE_EQ(t.updates_[0].gaze_x, 0.6);

  t.bed_.unplug(first);
  ASSERT_TRUE(t.waitFor([&] { return !t.present(7); }));
  ASSERT_TRUE(t.waitFor([&] { return t.presence_.size() == 2; }));
  EXPECT_EQ(t.presence_[1], std::make_pair(7u, false));
  EXPECT_EQ(t.service_->counters().removals, 1u);
  const int submits = t.bed_.log(first).interrupt_submits;
  for (int i = 0; i < 20; ++i) t.pump();
  EXPECT_EQ(t.bed_.log(first).interrupt_submits, submits) << "no resubmission to a gone device";

  const int second = t.bed_.plug(bootMouse());
  ASSERT_TRUE(t.waitFor([&] { return t.present(7); }));
  ASSERT_TRUE(t.waitFor([&] { return t.bed_.log(second).interrupt_in_flight == 1; }));
  ASSERT_EQ(t.presence_.size(), 3u);
  EXPECT_EQ(t.presence_[2], std::make_pair(7u, true));
  // A replugged mouse starts at the centre again.
  t.bed_.sendReport(second, {0x00, 0xF6, 0x00});
  ASSERT_TRUE(t.waitForUpdates(2));
  EXPECT_DOUBLE_EQ(t.updates_[1].gaze_x, 0.45);
  EXPECT_EQ(t.service_->counters().arrivals, 2u);
}

POINTER_TEST(UnplugWhileTheTransferIsInFlightCancelsIt) {
  const int mouse = t.bed_.plug(bootMouse());
  t.start({pointer(kMouseVid, kMousePid, v1::UsbPointer::RELATIVE_MOUSE, 7)});
  ASSERT_TRUE(t.waitFor([&] { return t.present(7); }));
  t.bed_.unplug(mouse, /*uevent_first=*/true);
  ASSERT_TRUE(t.waitFor([&] { return !t.present(7) && t.presence_.size() == 2; }));
  EXPECT_EQ(t.service_->counters().removals, 1u);
}

POINTER_TEST(StallingEndpointIsClearedAndRetried) {
  const int mouse = t.bed_.plug(bootMouse());
  t.start({pointer(kMouseVid, kMousePid, v1::UsbPointer::RELATIVE_MOUSE, 7)});
  ASSERT_TRUE(t.waitFor([&] { return t.present(7); }));
  t.bed_.stall(mouse, 3);
  t.bed_.sendReport(mouse, {0x00, 10, 10});
  ASSERT_TRUE(t.waitForUpdates(1));
  EXPECT_EQ(t.bed_.log(mouse).clear_halts, 3);
  EXPECT_EQ(t.service_->counters().transfer_errors, 3u);
  EXPECT_DOUBLE_EQ(t.updates_[0].gaze_x, 0.55);
  EXPECT_DOUBLE_EQ(t.updates_[0].gaze_y, 0.6);
  EXPECT_TRUE(t.present(7)) << "a stall is not an unplug";
  EXPECT_EQ(t.presence_.size(), 1u);
}

POINTER_TEST(MouseThatStallsSetProtocolStillStreams) {
  HidDeviceSpec spec = bootMouse();
  spec.stall_set_protocol = true;
  const int mouse = t.bed_.plug(spec);
  t.start({pointer(kMouseVid, kMousePid, v1::UsbPointer::RELATIVE_MOUSE, 7)});
  ASSERT_TRUE(t.waitFor([&] { return t.present(7); }));
  EXPECT_EQ(t.bed_.log(mouse).set_protocol_boot, 0);
  t.bed_.sendReport(mouse, {0x04, 0x00, 0xFF});
  ASSERT_TRUE(t.waitForUpdates(1));
  EXPECT_DOUBLE_EQ(t.updates_[0].gaze_y, 0.49);
  EXPECT_EQ(t.updates_[0].buttons, 4u);
}

POINTER_TEST(TabletWithoutAbsoluteAxesIsReleasedAndIgnored) {
  HidDeviceSpec spec = penTablet();
  spec.report_descriptor = testing::kRelativeMouseDescriptor;
  const int tablet = t.bed_.plug(spec);
  t.start({pointer(kTabletVid, kTabletPid, v1::UsbPointer::ABSOLUTE_POINTER, 3)});
  ASSERT_TRUE(t.waitFor([&] { return t.bed_.log(tablet).releases == 1; }));
  EXPECT_EQ(t.bed_.log(tablet).report_descriptor_reads, 1);
  EXPECT_EQ(t.bed_.log(tablet).attaches, 1) << "usbhid gets the interface back";
  EXPECT_EQ(t.bed_.log(tablet).interrupt_submits, 0);
  for (int i = 0; i < 20; ++i) t.pump();  // rescans must not retry it
  EXPECT_EQ(t.bed_.log(tablet).report_descriptor_reads, 1);
  EXPECT_TRUE(t.service_->presentDevices().empty());
  EXPECT_TRUE(t.presence_.empty());
}

}  // namespace
}  // namespace metawall::usb

int main(int argc, char** argv) {
  metawall::usb::testing::reexecUnderUmockdev(argv);
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
