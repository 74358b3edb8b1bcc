#include "usb_testbed.h"

#include <errno.h>
#include <fmt/format.h>
#include <linux/ioctl.h>
#include <linux/usbdevice_fs.h>
#include <sys/ioctl.h>
#include <umockdev.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <stdexcept>
#include <thread>

namespace metawall::usb::testing {
namespace {

constexpr size_t kSetupSize = 8;

std::string hex(const std::vector<uint8_t>& bytes) {
  std::string s;
  for (uint8_t b : bytes) s += fmt::format("{:02x}", b);
  return s;
}

// The sysfs "descriptors" attribute: the device descriptor followed by the configuration with
// one HID interface, its HID descriptor and one interrupt IN endpoint (USB 2.0 section 9.6, HID
// 1.11 section 6.2.1).
std::vector<uint8_t> descriptors(const HidDeviceSpec& spec) {
  const auto lo = [](unsigned v) { return static_cast<uint8_t>(v & 0xFF); };
  const auto hi = [](unsigned v) { return static_cast<uint8_t>(v >> 8); };
  const size_t rd = spec.report_descriptor.size();
  return {// Device: USB 2.0, class per interface, EP0 8 bytes, VID, PID, bcdDevice 1.00, 1 config.
          18, 0x01, 0x00, 0x02, 0x00, 0x00, 0x00, 8, lo(spec.vendor_id), hi(spec.vendor_id),
          lo(spec.product_id), hi(spec.product_id), 0x00, 0x01, 0, 0, 0, 1,
          // Configuration 1: 34 bytes in all, 1 interface, bus powered, 100 mA.
          9, 0x02, 34, 0, 1, 1, 0, 0xA0, 50,
          // Interface 0: 1 endpoint, HID, boot mouse or none.
          9, 0x04, 0, 0, 1, 0x03, static_cast<uint8_t>(spec.boot_mouse ? 1 : 0),
          static_cast<uint8_t>(spec.boot_mouse ? 2 : 0), 0,
          // HID 1.11, no country, one report descriptor of rd bytes.
          9, 0x21, 0x11, 0x01, 0, 1, 0x22, lo(static_cast<unsigned>(rd)),
          hi(static_cast<unsigned>(rd)),
          // Endpoint: interrupt IN, max packet, 10 ms.
          7, 0x05, spec.endpoint, 0x03, lo(spec.max_packet), hi(spec.max_packet), 10};
}

}  // namespace

struct Device {
  UsbTestbed::Impl* owner = nullptr;
  HidDeviceSpec spec;
  int devnum = 0;
  std::string sysfs, devnode;
  UMockdevIoctlBase* handler = nullptr;
  bool gone = false;
  bool driver_bound = false;
  int stalls_left = 0;
  bool halted = false;
  std::deque<UMockdevIoctlData*> in_flight;  // interrupt URBs waiting for a report (ref held)
  std::deque<UMockdevIoctlData*> completed;  // URBs ready to reap (ref held)
  std::deque<std::vector<uint8_t>> reports;
  DeviceLog log;
};

struct UsbTestbed::Impl {
  UMockdevTestbed* testbed = nullptr;
  mutable std::mutex mutex;  // guards every Device: the ioctl thread and the test thread share them
  std::vector<std::unique_ptr<Device>> devices;
  int next_devnum = 2;  // address 1 is the root hub's on a real bus

  // Completes interrupt URBs while reports (or stalls) are queued. Caller holds the mutex.
  static void flush(Device& d) {
    while (!d.in_flight.empty() && !d.halted && (d.stalls_left > 0 || !d.reports.empty())) {
      UMockdevIoctlData* urb_data = d.in_flight.front();
      d.in_flight.pop_front();
      auto* urb = reinterpret_cast<usbdevfs_urb*>(urb_data->data);
      if (d.stalls_left > 0) {
        --d.stalls_left;
        d.halted = true;  // like a real endpoint: halted until CLEAR_FEATURE(ENDPOINT_HALT)
        urb->status = -EPIPE;
        urb->actual_length = 0;
      } else {
        std::vector<uint8_t> report = std::move(d.reports.front());
        d.reports.pop_front();
        const size_t n = std::min<size_t>(report.size(), static_cast<size_t>(urb->buffer_length));
        if (n > 0) std::memcpy(urb->buffer, report.data(), n);
        urb->status = 0;
        urb->actual_length = static_cast<int>(n);
      }
      d.completed.push_back(urb_data);
    }
    d.log.interrupt_in_flight = static_cast<int>(d.in_flight.size());
  }

  static gboolean onIoctl(UMockdevIoctlBase*, UMockdevIoctlClient* client, gpointer user_data) {
    auto& d = *static_cast<Device*>(user_data);
    std::lock_guard lock(d.owner->mutex);
    return d.owner->handle(d, client) ? TRUE : FALSE;
  }

  bool handle(Device& d, UMockdevIoctlClient* client) {
    const unsigned long request = umockdev_ioctl_client_get_request(client);
    UMockdevIoctlData* arg = umockdev_ioctl_client_get_arg(client);
    const auto ok = [&] { umockdev_ioctl_client_complete(client, 0, 0); };
    const auto fail = [&](int err) { umockdev_ioctl_client_complete(client, -1, err); };

    // Reaping keeps working after a disconnect (USBDEVFS_CAP_REAP_AFTER_DISCONNECT).
    if (request == USBDEVFS_REAPURB || request == USBDEVFS_REAPURBNDELAY) {
      if (d.completed.empty()) {
        fail(d.gone ? ENODEV : EAGAIN);
        return true;
      }
      UMockdevIoctlData* urb_data = d.completed.front();
      d.completed.pop_front();
      UMockdevIoctlData* ptr = umockdev_ioctl_data_resolve(arg, 0, sizeof(void*), nullptr);
      umockdev_ioctl_data_set_ptr(ptr, 0, urb_data);
      ok();
      umockdev_ioctl_data_unref(ptr);
      umockdev_ioctl_data_unref(urb_data);
      return true;
    }
    if (request == USBDEVFS_DISCARDURB) {
      const auto addr = reinterpret_cast<gulong>(*reinterpret_cast<void**>(arg->data));
      for (auto it = d.in_flight.begin(); it != d.in_flight.end(); ++it) {
        if ((*it)->client_addr == addr) {
          auto* urb = reinterpret_cast<usbdevfs_urb*>((*it)->data);
          urb->status = -ENOENT;
          urb->actual_length = 0;
          d.completed.push_back(*it);
          d.in_flight.erase(it);
          ++d.log.discards;
          d.log.interrupt_in_flight = static_cast<int>(d.in_flight.size());
          ok();
          return true;
        }
      }
      fail(EINVAL);
      return true;
    }
    if (d.gone) {
      fail(ENODEV);
      return true;
    }

    switch (request) {
      case USBDEVFS_GET_CAPABILITIES: {
        UMockdevIoctlData* caps = umockdev_ioctl_data_resolve(arg, 0, sizeof(uint32_t), nullptr);
        *reinterpret_cast<uint32_t*>(caps->data) =
            USBDEVFS_CAP_BULK_CONTINUATION | USBDEVFS_CAP_NO_PACKET_SIZE_LIM |
            USBDEVFS_CAP_REAP_AFTER_DISCONNECT | USBDEVFS_CAP_ZERO_PACKET;
        ok();
        umockdev_ioctl_data_unref(caps);
        return true;
      }
      case USBDEVFS_CLAIMINTERFACE:
        ++d.log.claims;
        ok();
        return true;
      case USBDEVFS_RELEASEINTERFACE:
        ++d.log.releases;
        ok();
        return true;
      case USBDEVFS_CLEAR_HALT:
        ++d.log.clear_halts;
        d.halted = false;
        ok();
        flush(d);
        return true;
      case USBDEVFS_GETDRIVER: {
        if (!d.driver_bound) {
          fail(ENODATA);
          return true;
        }
        UMockdevIoctlData* gd =
            umockdev_ioctl_data_resolve(arg, 0, sizeof(usbdevfs_getdriver), nullptr);
        auto* getdriver = reinterpret_cast<usbdevfs_getdriver*>(gd->data);
        std::snprintf(getdriver->driver, sizeof getdriver->driver, "usbhid");
        ok();
        umockdev_ioctl_data_unref(gd);
        return true;
      }
      case USBDEVFS_IOCTL: {
        UMockdevIoctlData* io =
            umockdev_ioctl_data_resolve(arg, 0, sizeof(usbdevfs_ioctl), nullptr);
        const int code = reinterpret_cast<usbdevfs_ioctl*>(io->data)->ioctl_code;
        umockdev_ioctl_data_unref(io);
        if (code == static_cast<int>(USBDEVFS_DISCONNECT)) {
          if (!d.driver_bound) {
            fail(ENODATA);
            return true;
          }
          d.driver_bound = false;
          ++d.log.detaches;
          ok();
          return true;
        }
        if (code == static_cast<int>(USBDEVFS_CONNECT)) {
          d.driver_bound = true;
          ++d.log.attaches;
          ok();
          return true;
        }
        fail(ENOTTY);
        return true;
      }
      case USBDEVFS_SUBMITURB:
        return submit(d, client, arg);
      default:
        std::fprintf(stderr, "usb_testbed: unhandled ioctl %#lx on %s\n", request,
                     d.devnode.c_str());
        fail(ENOTTY);
        return true;
    }
  }

  bool submit(Device& d, UMockdevIoctlClient* client, UMockdevIoctlData* arg) {
    UMockdevIoctlData* urb_data =
        umockdev_ioctl_data_resolve(arg, 0, sizeof(usbdevfs_urb), nullptr);
    auto* urb = reinterpret_cast<usbdevfs_urb*>(urb_data->data);
    UMockdevIoctlData* buffer =
        umockdev_ioctl_data_resolve(urb_data, G_STRUCT_OFFSET(usbdevfs_urb, buffer),
                                    static_cast<gsize>(urb->buffer_length), nullptr);
    umockdev_ioctl_data_unref(buffer);  // stays alive as urb_data's child

    if (urb->type == USBDEVFS_URB_TYPE_CONTROL &&
        static_cast<size_t>(urb->buffer_length) >= kSetupSize) {
      auto* setup = static_cast<uint8_t*>(urb->buffer);
      const uint8_t type = setup[0], req = setup[1];
      const unsigned value = setup[2] | (setup[3] << 8);
      const unsigned length = setup[6] | (setup[7] << 8);
      urb->status = 0;
      urb->actual_length = 0;
      if (type == 0x21 && req == 0x0B && !d.spec.stall_set_protocol) {  // SET_PROTOCOL
        if (value == 0) ++d.log.set_protocol_boot;
      } else if (type == 0x81 && req == 0x06 && value == 0x2200) {  // GET_DESCRIPTOR(Report)
        ++d.log.report_descriptor_reads;
        const size_t n = std::min<size_t>(
            {d.spec.report_descriptor.size(), length, urb->buffer_length - kSetupSize});
        std::memcpy(setup + kSetupSize, d.spec.report_descriptor.data(), n);
        urb->actual_length = static_cast<int>(n);
      } else {
        urb->status = -EPIPE;  // a request this device does not know: protocol stall
      }
      d.completed.push_back(urb_data);
      umockdev_ioctl_client_complete(client, 0, 0);
      return true;
    }
    if (urb->type == USBDEVFS_URB_TYPE_INTERRUPT && urb->endpoint == d.spec.endpoint) {
      ++d.log.interrupt_submits;
      if (d.halted) {
        // Submitting to a halted endpoint fails at once with a stall.
        urb->status = -EPIPE;
        urb->actual_length = 0;
        d.completed.push_back(urb_data);
      } else {
        d.in_flight.push_back(urb_data);
        flush(d);
      }
      d.log.interrupt_in_flight = static_cast<int>(d.in_flight.size());
      umockdev_ioctl_client_complete(client, 0, 0);
      return true;
    }
    std::fprintf(stderr, "usb_testbed: unexpected URB type %d endpoint %#x on %s\n", urb->type,
                 urb->endpoint, d.devnode.c_str());
    umockdev_ioctl_data_unref(urb_data);
    umockdev_ioctl_client_complete(client, -1, EINVAL);
    return true;
  }
};

namespace {
bool preloaded() {
  const char* preload = std::getenv("LD_PRELOAD");
  return preload != nullptr && std::strstr(preload, "libumockdev-preload") != nullptr;
}
}  // namespace

void reexecUnderUmockdev(char** argv) {
  if (preloaded()) return;
  const char* old = std::getenv("LD_PRELOAD");
  std::string preload = "libumockdev-preload.so.0";
  if (old != nullptr && *old != '\0') preload += std::string(":") + old;
  setenv("LD_PRELOAD", preload.c_str(), 1);
  // An ASan build must not insist on its runtime coming first in the library list.
  const char* asan = std::getenv("ASAN_OPTIONS");
  std::string asan_options = "verify_asan_link_order=0";
  if (asan != nullptr && *asan != '\0') asan_options = std::string(asan) + ":" + asan_options;
  setenv("ASAN_OPTIONS", asan_options.c_str(), 1);
  execv("/proc/self/exe", argv);
  std::perror("execv under umockdev");
  std::exit(127);
}

UsbTestbed::UsbTestbed() : impl_(std::make_unique<Impl>()) {
  if (!preloaded()) {
    throw std::runtime_error("UsbTestbed needs libumockdev-preload (reexecUnderUmockdev)");
  }
  impl_->testbed = umockdev_testbed_new();
}

UsbTestbed::~UsbTestbed() {
  for (auto& d : impl_->devices) {
    umockdev_testbed_detach_ioctl(impl_->testbed, d->devnode.c_str(), nullptr);
  }
  {
    std::lock_guard lock(impl_->mutex);
    for (auto& d : impl_->devices) {
      for (UMockdevIoctlData* u : d->in_flight) umockdev_ioctl_data_unref(u);
      for (UMockdevIoctlData* u : d->completed) umockdev_ioctl_data_unref(u);
      d->in_flight.clear();
      d->completed.clear();
    }
  }
  g_object_unref(impl_->testbed);
  for (auto& d : impl_->devices) g_object_unref(d->handler);
}

int UsbTestbed::plug(const HidDeviceSpec& spec) {
  auto owned = std::make_unique<Device>();
  Device& d = *owned;
  d.owner = impl_.get();
  d.spec = spec;
  d.driver_bound = spec.kernel_driver_bound;
  {
    std::lock_guard lock(impl_->mutex);
    d.devnum = impl_->next_devnum++;
    impl_->devices.push_back(std::move(owned));
  }
  d.sysfs = fmt::format("/sys/devices/usb{}", d.devnum);
  d.devnode = fmt::format("/dev/bus/usb/001/{:03}", d.devnum);
  d.handler = umockdev_ioctl_base_new();
  g_signal_connect(d.handler, "handle-ioctl", G_CALLBACK(&Impl::onIoctl), &d);
  // The handler first, so that an open() right after the "add" uevent finds it.
  if (!umockdev_testbed_attach_ioctl(impl_->testbed, d.devnode.c_str(), d.handler, nullptr)) {
    throw std::runtime_error("umockdev_testbed_attach_ioctl failed for " + d.devnode);
  }
  const std::string record = fmt::format(
      "P: /devices/usb{0}\n"
      "N: bus/usb/001/{0:03}\n"
      "E: SUBSYSTEM=usb\n"
      "E: DEVTYPE=usb_device\n"
      "E: DRIVER=usb\n"
      "E: BUSNUM=001\n"
      "E: DEVNUM={0:03}\n"
      "E: DEVNAME=/dev/bus/usb/001/{0:03}\n"
      "A: busnum=1\\n\n"
      "A: devnum={0}\\n\n"
      "A: bConfigurationValue=1\\n\n"
      "A: speed=12\\n\n"
      "H: descriptors={1}\n",
      d.devnum, hex(descriptors(spec)));
  GError* error = nullptr;
  if (!umockdev_testbed_add_from_string(impl_->testbed, record.c_str(), &error)) {
    std::string message = error ? error->message : "unknown error";
    if (error) g_error_free(error);
    throw std::runtime_error("umockdev_testbed_add_from_string: " + message);
  }
  return static_cast<int>(impl_->devices.size() - 1);
}

void UsbTestbed::unplug(int device, bool uevent_first) {
  Device& d = *impl_->devices.at(static_cast<size_t>(device));
  auto kill = [&] {
    std::lock_guard lock(impl_->mutex);
    d.gone = true;
    // usb_hcd_flush_endpoint: every URB still queued ends with -ESHUTDOWN.
    for (UMockdevIoctlData* u : d.in_flight) {
      auto* urb = reinterpret_cast<usbdevfs_urb*>(u->data);
      urb->status = -ESHUTDOWN;
      urb->actual_length = 0;
      d.completed.push_back(u);
    }
    d.in_flight.clear();
    d.log.interrupt_in_flight = 0;
  };
  if (!uevent_first) kill();
  umockdev_testbed_uevent(impl_->testbed, d.sysfs.c_str(), "remove");
  if (uevent_first) {
    std::lock_guard lock(impl_->mutex);
    d.gone = true;  // ioctls fail from now on; URBs stay in flight until discarded
  }
  umockdev_testbed_remove_device(impl_->testbed, d.sysfs.c_str());
  if (uevent_first) kill();
}

void UsbTestbed::sendReport(int device, std::vector<uint8_t> report) {
  std::lock_guard lock(impl_->mutex);
  Device& d = *impl_->devices.at(static_cast<size_t>(device));
  d.reports.push_back(std::move(report));
  Impl::flush(d);
}

void UsbTestbed::stall(int device, int count) {
  std::lock_guard lock(impl_->mutex);
  Device& d = *impl_->devices.at(static_cast<size_t>(device));
  d.stalls_left += count;
  Impl::flush(d);
}

DeviceLog UsbTestbed::log(int device) const {
  std::lock_guard lock(impl_->mutex);
  return impl_->devices.at(static_cast<size_t>(device))->log;
}

size_t UsbTestbed::queuedReports(int device) const {
  std::lock_guard lock(impl_->mutex);
  return impl_->devices.at(static_cast<size_t>(device))->reports.size();
}

bool UsbTestbed::waitFor(const std::function<bool()>& condition, const std::function<void()>& pump,
                         std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!condition()) {
    if (std::chrono::steady_clock::now() >= deadline) return condition();
    if (pump) {
      pump();
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
  return true;
}

}  // namespace metawall::usb::testing
