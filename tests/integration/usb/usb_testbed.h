// A umockdev testbed with emulated USB HID devices, for tests that drive the real libusb (and
// libs/usb) against them. Each device is a sysfs entry (device and configuration descriptors, as
// the kernel exposes them) plus a /dev/bus/usb node whose usbdevfs ioctls (claim, SUBMITURB,
// REAPURBNDELAY, DISCARDURB, CLEAR_HALT, GETDRIVER, ...) are answered here, on umockdev's ioctl
// thread, the way the kernel's usbfs answers them: control requests of the HID class, and
// interrupt IN URBs completed with the reports a test queues.
//
// The process (or the child processes it starts) must run under umockdev's preload library:
// reexecUnderUmockdev() at the top of main() arranges that. Not copyable; one per test.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace metawall::usb::testing {

// If this process is not yet running under libumockdev-preload, re-executes it with
// LD_PRELOAD set (what umockdev-wrapper does); returns only when the preload is active.
void reexecUnderUmockdev(char** argv);

struct HidDeviceSpec {
  uint16_t vendor_id = 0, product_id = 0;
  // Interface class HID; subclass 1 + protocol 2 = boot mouse, else subclass 0 / protocol 0.
  bool boot_mouse = true;
  std::vector<uint8_t> report_descriptor;  // served by GET_DESCRIPTOR(Report)
  uint8_t endpoint = 0x81;
  uint16_t max_packet = 8;
  // GETDRIVER reports "usbhid" until the interface is detached (USBDEVFS_DISCONNECT).
  bool kernel_driver_bound = false;
  // SET_PROTOCOL is answered with a STALL (a report-protocol-only device).
  bool stall_set_protocol = false;
};

// What one emulated device saw, for assertions.
struct DeviceLog {
  int set_protocol_boot = 0;  // SET_PROTOCOL(0) requests
  int report_descriptor_reads = 0;
  int claims = 0, releases = 0;
  int detaches = 0, attaches = 0;  // USBDEVFS_DISCONNECT / CONNECT of the kernel driver
  int clear_halts = 0;
  int interrupt_submits = 0;
  int discards = 0;
  int interrupt_in_flight = 0;  // interrupt IN URBs submitted and not yet completed
};

class UsbTestbed {
 public:
  UsbTestbed();
  ~UsbTestbed();
  UsbTestbed(const UsbTestbed&) = delete;
  UsbTestbed& operator=(const UsbTestbed&) = delete;

  // Adds a device on bus 1 at a fresh address (the kernel never reuses one at once either) and
  // emits its "add" uevent. Returns its handle for the calls below.
  int plug(const HidDeviceSpec& spec);
  // Unplugs like the kernel does: URBs in flight complete with -ESHUTDOWN, later ioctls fail
  // with ENODEV, then the "remove" uevent and the sysfs entry goes.
  // `uevent_first`: the remove uevent comes before the URBs are killed (an unplug seen by udev
  // while a transfer is still in flight).
  void unplug(int device, bool uevent_first = false);

  // Queues one interrupt IN report; it completes the oldest interrupt URB in flight (now, or
  // as soon as one is submitted).
  void sendReport(int device, std::vector<uint8_t> report);
  // The next `count` interrupt URBs complete with -EPIPE (a stalled endpoint) instead of data,
  // until the host clears the halt (each stall needs its own CLEAR_HALT before data flows).
  void stall(int device, int count);

  DeviceLog log(int device) const;
  // Reports queued by sendReport and not yet delivered to an URB.
  size_t queuedReports(int device) const;

  // Waits (polling every millisecond, up to `timeout`) until `condition` holds; while waiting,
  // `pump` runs (e.g. the event loop for a slice). Returns the condition's last value.
  static bool waitFor(const std::function<bool()>& condition, const std::function<void()>& pump,
                      std::chrono::milliseconds timeout = std::chrono::milliseconds(10000));

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace metawall::usb::testing
