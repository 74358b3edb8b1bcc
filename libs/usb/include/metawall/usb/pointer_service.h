// USB HID pointers read through libusb 1.0 on a daemon's libevent loop (docs/ARCHITECTURE.md data
// flow step 1, "USB pointer ─libusb─▶ stated"). The wall file's usb_pointers choose devices by
// VID:PID and give each the device id it reports as, like a handheld's. Relative mice (HID boot
// protocol) are integrated into a gaze point on the wall (libs/usb/boot_mouse.h); absolute pointers
// (tablets, touch digitizers) are decoded by the layout their report descriptor declares
// (libs/usb/hid_descriptor.h).
//
// Threads: a PointerService belongs to the thread that runs `loop`; it is created, used and
// destroyed there, and its callbacks run there. libusb never gets a thread of its own: its file
// descriptors are watched by libevent and its timeouts by a loop Timer.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/net/event_loop.h"
#include "metawall/v1/wall.pb.h"
#include "metawall/wall/geometry.h"

namespace metawall::usb {

struct PointerUpdate {
  uint32_t device_id;     // from the wall file's usb_pointers
  double gaze_x, gaze_y;  // normalized wall coordinates, origin top-left, clamped to [0, 1]
  uint32_t buttons;       // bit i = button i
  uint64_t time_us;       // net::wallClockUs() when the report was reaped
};

struct PointerCallbacks {
  // One call per well-formed interrupt report of a configured device. Neither callback may
  // destroy the PointerService.
  std::function<void(const PointerUpdate&)> on_update;
  // present = true once a configured device is opened and its transfer is in flight; false when
  // it is unplugged (or the service closes it after an error it cannot retry). Called once per
  // state change; never during the service's destruction.
  std::function<void(uint32_t device_id, bool present)> on_presence;  // plug / unplug
};

class PointerService {
 public:
  // Starts libusb on the daemon's loop (libusb pollfds watched by libevent; timeouts by a loop
  // timer; no thread). Devices present now and hot-plugged later whose VID:PID matches `pointers`
  // are opened, HID boot protocol set where relevant, interrupt IN transfers kept in flight.
  // An error only if libusb cannot start at all; no matching device is not an error.
  //
  // `pointers` and `geometry` are copied; an invalid `geometry` (wall::validateGeometry) is an
  // error. Hotplug uses libusb_hotplug_register_callback where libusb has LIBUSB_CAP_HAS_HOTPLUG
  // (umockdev emulates its uevents too), and a periodic re-enumeration from a loop timer
  // otherwise. `loop` must outlive the service. Callbacks may be empty. A device that matches but
  // cannot be opened (claimed by another program, no HID interface, a report descriptor without
  // absolute X/Y) is logged and left alone until it is plugged in again.
  //
  // libusb fds that the loop cannot watch (epoll refuses regular files, which is what umockdev's
  // emulated device nodes are) are served from a 2 ms loop timer; real usbfs nodes are watched.
  static core::Result<std::unique_ptr<PointerService>> start(
      net::EventLoop& loop, std::span<const v1::UsbPointer> pointers,
      const wall::WallGeometry& geometry, PointerCallbacks callbacks);
  // Knobs for tests and for hosts without working hotplug.
  struct Options {
    // Re-enumerate every rescan_period instead of using libusb hotplug even where it works.
    bool force_rescan = false;
    std::chrono::milliseconds rescan_period{1000};
  };
  static core::Result<std::unique_ptr<PointerService>> start(
      net::EventLoop& loop, std::span<const v1::UsbPointer> pointers,
      const wall::WallGeometry& geometry, PointerCallbacks callbacks, const Options& options);

  // Cancels every transfer in flight, waits (at most 2 s, on libusb's own event handling) for
  // their callbacks, releases the interfaces, re-attaches kernel drivers it detached, closes
  // libusb. No callback runs during destruction, and none after.
  ~PointerService();
  PointerService(const PointerService&) = delete;
  PointerService& operator=(const PointerService&) = delete;

  struct Counters {
    uint64_t reports;            // well-formed reports delivered through on_update
    uint64_t malformed_reports;  // reports too short or not matching the device's layout
    uint64_t transfer_errors;    // failed transfers: stall, error, timeout, overflow, no device
    uint64_t arrivals;           // configured devices opened (each plug-in counts once)
    uint64_t removals;           // configured devices lost (unplugged or failed for good)
  };
  Counters counters() const;

  // Device ids of the configured pointers that are open right now, ascending. For tests and logs.
  std::vector<uint32_t> presentDevices() const;

  class Impl;  // defined in pointer_service.cpp

 private:
  explicit PointerService(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace metawall::usb
