#include "metawall/usb/pointer_service.h"

#include <fmt/format.h>
#include <libusb.h>
#include <poll.h>

#include <algorithm>
#include <map>
#include <optional>
#include <set>

#include "metawall/core/log.h"
#include "metawall/usb/boot_mouse.h"
#include "metawall/usb/hid_descriptor.h"

namespace metawall::usb {
namespace {

using std::chrono::microseconds;
using std::chrono::milliseconds;

// HID class requests and descriptors (USB HID 1.11 sections 7.1 and 7.2).
constexpr uint8_t kHidClass = 3;
constexpr uint8_t kHidSubclassBoot = 1;
constexpr uint8_t kHidProtocolMouse = 2;
constexpr uint8_t kHidRequestSetProtocol = 0x0B;
constexpr uint16_t kHidBootProtocol = 0;
constexpr uint8_t kHidDescriptorType = 0x21;
constexpr uint8_t kHidReportDescriptorType = 0x22;
// bmRequestType values (USB 2.0 section 9.3.1): device-to-host standard request to an interface
// (GET_DESCRIPTOR of a class descriptor), host-to-device class request to an interface.
constexpr uint8_t kRequestInStandardInterface = 0x81;
constexpr uint8_t kRequestOutClassInterface = 0x21;

// Control requests of the open sequence get this long; a device that does not answer in time is
// left alone until it is plugged in again.
constexpr unsigned kControlTimeoutMs = 1000;
// A report descriptor is at most this long (wDescriptorLength is 16 bits; real ones are < 1 KiB).
constexpr uint16_t kMaxReportDescriptor = 4096;
// Retrying a stalled or failing endpoint: first after 10 ms, doubling up to 1 s, so a stuck
// device costs a few ioctls a second rather than a busy loop.
constexpr microseconds kFirstBackoff = milliseconds(10);
constexpr microseconds kMaxBackoff = milliseconds(1000);
// How often fds that the event loop cannot watch (regular files) are served.
constexpr microseconds kAlwaysReadyPeriod{2000};
// How long the destructor waits for cancelled transfers to come back.
constexpr int kTeardownWaitMs = 2000;

std::string usbError(int code) {
  return libusb_error_name(code);
}

}  // namespace

class PointerService::Impl {
 public:
  struct Device;

  Impl(net::EventLoop& loop, std::span<const v1::UsbPointer> pointers,
       const wall::WallGeometry& geometry, PointerCallbacks callbacks)
      : loop_(loop),
        pointers_(pointers.begin(), pointers.end()),
        geometry_(geometry),
        callbacks_(std::move(callbacks)),
        timeout_timer_(loop, [this] { handleEvents(); }),
        pending_timer_(loop, [this] { processPending(); }),
        rescan_timer_(loop, [this] { rescan(); }),
        always_ready_timer_(loop, [this] { handleEvents(); }),
        finish_timer_(loop, [this] { finalizeFinished(); }) {}

  ~Impl();

  core::Status start(const PointerService::Options& options);

  Counters counters_{};
  std::vector<uint32_t> presentDevices() const {
    std::vector<uint32_t> ids;
    for (const auto& [dev, d] : devices_) {
      if (d->streaming) ids.push_back(d->config.device_id());
    }
    std::sort(ids.begin(), ids.end());
    return ids;
  }

  struct Device {
    Impl* impl = nullptr;
    v1::UsbPointer config;
    bool absolute = false;
    libusb_device* device = nullptr;  // one reference held
    libusb_device_handle* handle = nullptr;
    int interface_number = -1;
    bool claimed = false;
    bool detached_kernel_driver = false;
    uint8_t endpoint = 0;
    int buffer_size = 0;
    uint16_t report_descriptor_length = 0;

    libusb_transfer* interrupt = nullptr;
    libusb_transfer* control = nullptr;
    std::vector<uint8_t> interrupt_buffer, control_buffer;
    bool interrupt_in_flight = false, control_in_flight = false;
    std::function<void(Device&, libusb_transfer&)> control_done;

    bool streaming = false;  // opened, presence reported, interrupt transfer kept in flight
    bool closing = false;
    bool finished = false;  // closing and idle: to be released by finalizeFinished()
    bool lost = false;      // unplugged: no kernel driver to give the interface back to
    std::unique_ptr<net::Timer> retry_timer;
    microseconds backoff = kFirstBackoff;
    bool stalled = false;

    std::optional<MouseIntegrator> mouse;
    AbsolutePointerLayout layout;

    bool idle() const { return !interrupt_in_flight && !control_in_flight; }
  };

 private:
  static void LIBUSB_CALL onPollfdAdded(int fd, short events, void* self);
  static void LIBUSB_CALL onPollfdRemoved(int fd, void* self);
  static int LIBUSB_CALL onHotplug(libusb_context* ctx, libusb_device* device,
                                   libusb_hotplug_event event, void* self);
  static void LIBUSB_CALL onInterruptDone(libusb_transfer* transfer);
  static void LIBUSB_CALL onControlDone(libusb_transfer* transfer);

  void watchFd(int fd, short events);
  void unwatchFd(int fd);
  void handleEvents();
  void armTimeout();
  void processPending();
  void rescan();

  const v1::UsbPointer* configFor(libusb_device* device) const;
  void arrive(libusb_device* device);
  void leave(libusb_device* device);
  core::Status open(Device& d);
  void submitControl(Device& d, uint8_t request_type, uint8_t request, uint16_t value,
                     uint16_t index, uint16_t length,
                     std::function<void(Device&, libusb_transfer&)> done);
  void afterSetProtocol(Device& d, libusb_transfer& t);
  void afterReportDescriptor(Device& d, libusb_transfer& t);
  void startStreaming(Device& d);
  void submitInterrupt(Device& d);
  void interruptDone(Device& d, libusb_transfer& t);
  void deliver(Device& d, std::span<const uint8_t> report);
  void scheduleRetry(Device& d);
  void retry(Device& d);
  void fail(Device& d, const std::string& why);
  // Starts closing `d`: cancels what is in flight; the device is released once idle.
  void close(Device& d, bool lost);
  void finishIfIdle(Device& d);
  // Releases and closes every device whose transfers are all back.
  void finalizeFinished();

  net::EventLoop& loop_;
  std::vector<v1::UsbPointer> pointers_;
  wall::WallGeometry geometry_;
  PointerCallbacks callbacks_;
  libusb_context* ctx_ = nullptr;
  bool hotplug_ = false;
  libusb_hotplug_callback_handle hotplug_handle_ = 0;
  bool tearing_down_ = false;

  std::map<int, std::unique_ptr<net::FdWatcher>> fd_watchers_;
  net::Timer timeout_timer_;
  net::Timer pending_timer_;
  net::Timer rescan_timer_;
  std::set<int> always_ready_fds_;
  net::Timer always_ready_timer_;
  net::Timer finish_timer_;
  std::vector<libusb_device*> pending_arrivals_, pending_removals_;  // each holds a reference
  std::map<libusb_device*, std::unique_ptr<Device>> devices_;
  // Devices that matched but could not be opened; not retried until plugged in again. Each holds
  // a reference, so that the pointer stays a valid identity.
  std::set<libusb_device*> failed_;
  core::RateLimitedLog log_{2.0, 10.0};
};

// ---- libusb event plumbing -----------------------------------------------------------------

void LIBUSB_CALL PointerService::Impl::onPollfdAdded(int fd, short events, void* self) {
  static_cast<Impl*>(self)->watchFd(fd, events);
}

void LIBUSB_CALL PointerService::Impl::onPollfdRemoved(int fd, void* self) {
  static_cast<Impl*>(self)->unwatchFd(fd);
}

void PointerService::Impl::watchFd(int fd, short events) {
  unwatchFd(fd);
  const net::FdReady interest{.read = (events & POLLIN) != 0, .write = (events & POLLOUT) != 0};
  auto watcher = std::make_unique<net::FdWatcher>(loop_, fd, interest,
                                                  [this](net::FdReady) { handleEvents(); });
  if (watcher->start()) {
    fd_watchers_[fd] = std::move(watcher);
    return;
  }
  // epoll refuses regular files (EPERM); poll() calls them always ready. Real usbfs nodes are
  // character devices, but an emulated one (umockdev) is a file: serve it from a short periodic
  // timer instead, which is what poll() would amount to.
  MW_DEBUG("usb: libusb fd {} cannot be watched by the event loop; polling it every {} us", fd,
           kAlwaysReadyPeriod.count());
  always_ready_fds_.insert(fd);
  if (!always_ready_timer_.active()) always_ready_timer_.startPeriodic(kAlwaysReadyPeriod);
}

void PointerService::Impl::unwatchFd(int fd) {
  if (always_ready_fds_.erase(fd) && always_ready_fds_.empty()) always_ready_timer_.stop();
  fd_watchers_.erase(fd);
}

void PointerService::Impl::handleEvents() {
  timeval zero{0, 0};
  // Never blocks: the fds said there is work, or a libusb timeout is due.
  const int rc = libusb_handle_events_timeout_completed(ctx_, &zero, nullptr);
  if (rc != 0 && rc != LIBUSB_ERROR_INTERRUPTED) {
    log_.log(core::LogLevel::kWarn, fmt::format("usb: libusb event handling: {}", usbError(rc)));
  }
  armTimeout();
}

void PointerService::Impl::armTimeout() {
  // With timerfd (Linux) libusb's timeouts arrive on one of its fds and this says 0; elsewhere a
  // loop timer stands in for poll()'s timeout.
  timeval tv{};
  if (libusb_get_next_timeout(ctx_, &tv) == 1) {
    timeout_timer_.start(microseconds(int64_t{tv.tv_sec} * 1000000 + tv.tv_usec));
  } else {
    timeout_timer_.stop();
  }
}

int LIBUSB_CALL PointerService::Impl::onHotplug(libusb_context*, libusb_device* device,
                                                libusb_hotplug_event event, void* self) {
  // Opening and control requests wait for the loop's next pass: libusb runs this callback inside
  // its own event handling (or inside libusb_hotplug_register_callback).
  auto* impl = static_cast<Impl*>(self);
  libusb_ref_device(device);
  if (event == LIBUSB_HOTPLUG_EVENT_DEVICE_ARRIVED) {
    impl->pending_arrivals_.push_back(device);
  } else {
    impl->pending_removals_.push_back(device);
  }
  impl->pending_timer_.start(microseconds(0));
  return 0;  // stay registered
}

void PointerService::Impl::processPending() {
  std::vector<libusb_device*> removals, arrivals;
  removals.swap(pending_removals_);
  arrivals.swap(pending_arrivals_);
  for (libusb_device* dev : arrivals) {
    // A device that arrived and left in one pass is not opened.
    auto gone = std::find(removals.begin(), removals.end(), dev);
    if (gone == removals.end()) arrive(dev);
  }
  for (libusb_device* dev : removals) leave(dev);
  for (libusb_device* dev : arrivals) libusb_unref_device(dev);
  for (libusb_device* dev : removals) libusb_unref_device(dev);
}

void PointerService::Impl::rescan() {
  libusb_device** list = nullptr;
  const ssize_t n = libusb_get_device_list(ctx_, &list);
  if (n < 0) {
    log_.log(core::LogLevel::kWarn, fmt::format("usb: listing devices: {}", usbError(int(n))));
    return;
  }
  std::set<libusb_device*> now(list, list + n);
  std::vector<libusb_device*> gone;
  for (const auto& [dev, d] : devices_) {
    if (!now.count(dev)) gone.push_back(dev);
  }
  for (libusb_device* dev : failed_) {
    if (!now.count(dev)) gone.push_back(dev);
  }
  for (libusb_device* dev : gone) leave(dev);
  for (ssize_t i = 0; i < n; ++i) arrive(list[i]);
  libusb_free_device_list(list, 1);
}

// ---- devices ---------------------------------------------------------------------------------

const v1::UsbPointer* PointerService::Impl::configFor(libusb_device* device) const {
  libusb_device_descriptor desc{};
  if (libusb_get_device_descriptor(device, &desc) != 0) return nullptr;
  for (const v1::UsbPointer& p : pointers_) {
    if (p.vendor_id() == desc.idVendor && p.product_id() == desc.idProduct) return &p;
  }
  return nullptr;
}

void PointerService::Impl::arrive(libusb_device* device) {
  if (tearing_down_ || devices_.count(device) || failed_.count(device)) return;
  const v1::UsbPointer* config = configFor(device);
  if (config == nullptr) return;  // not one of ours
  for (const auto& [dev, d] : devices_) {
    if (!d->closing && d->config.device_id() == config->device_id()) {
      log_.log(core::LogLevel::kWarn,
               fmt::format("usb: a second {:04x}:{:04x} is ignored; device {} is already open",
                           config->vendor_id(), config->product_id(), config->device_id()));
      return;
    }
  }
  auto owned = std::make_unique<Device>();
  Device& d = *owned;
  d.impl = this;
  d.config = *config;
  d.absolute = config->kind() == v1::UsbPointer::ABSOLUTE_POINTER;
  d.device = libusb_ref_device(device);
  d.retry_timer = std::make_unique<net::Timer>(loop_, [this, &d] { retry(d); });
  devices_.emplace(device, std::move(owned));
  if (core::Status st = open(d); !st) fail(d, st.error().message());
}

void PointerService::Impl::leave(libusb_device* device) {
  if (auto f = failed_.find(device); f != failed_.end()) {
    libusb_unref_device(*f);
    failed_.erase(f);
  }
  auto it = devices_.find(device);
  if (it != devices_.end()) close(*it->second, /*lost=*/true);
}

core::Status PointerService::Impl::open(Device& d) {
  const std::string name = fmt::format(
      "{:04x}:{:04x} (device {}, bus {} address {})", d.config.vendor_id(), d.config.product_id(),
      d.config.device_id(), libusb_get_bus_number(d.device), libusb_get_device_address(d.device));
  libusb_config_descriptor* cfg = nullptr;
  if (int rc = libusb_get_active_config_descriptor(d.device, &cfg); rc != 0) {
    return core::Error(fmt::format("{}: reading the configuration: {}", name, usbError(rc)));
  }
  // The first HID interface with an interrupt IN endpoint; for a mouse a boot mouse first.
  int best_score = -1;
  for (int i = 0; i < cfg->bNumInterfaces; ++i) {
    const libusb_interface& itf = cfg->interface[i];
    for (int a = 0; a < itf.num_altsetting; ++a) {
      const libusb_interface_descriptor& alt = itf.altsetting[a];
      if (alt.bInterfaceClass != kHidClass || alt.bAlternateSetting != 0) continue;
      const libusb_endpoint_descriptor* in = nullptr;
      for (int e = 0; e < alt.bNumEndpoints; ++e) {
        const libusb_endpoint_descriptor& ep = alt.endpoint[e];
        if ((ep.bEndpointAddress & LIBUSB_ENDPOINT_DIR_MASK) == LIBUSB_ENDPOINT_IN &&
            (ep.bmAttributes & LIBUSB_TRANSFER_TYPE_MASK) == LIBUSB_TRANSFER_TYPE_INTERRUPT) {
          in = &ep;
          break;
        }
      }
      if (in == nullptr) continue;
      const bool boot_mouse =
          alt.bInterfaceSubClass == kHidSubclassBoot && alt.bInterfaceProtocol == kHidProtocolMouse;
      const int score = (!d.absolute && boot_mouse) ? 1 : 0;
      if (score <= best_score) continue;
      best_score = score;
      d.interface_number = alt.bInterfaceNumber;
      d.endpoint = in->bEndpointAddress;
      d.buffer_size = std::clamp<int>(in->wMaxPacketSize & 0x7FF, 8, 1024);
      d.report_descriptor_length = 0;
      // The HID descriptor (section 6.2.1) follows the interface descriptor; it gives the report
      // descriptor's length.
      const uint8_t* extra = alt.extra;
      for (int off = 0; off + 2 <= alt.extra_length && extra[off] >= 2;) {
        const int len = extra[off];
        if (off + len > alt.extra_length) break;
        if (extra[off + 1] == kHidDescriptorType && len >= 9) {
          const int num = extra[off + 5];
          for (int k = 0; k < num && off + 9 + 3 * k <= len; ++k) {
            if (extra[off + 6 + 3 * k] == kHidReportDescriptorType) {
              d.report_descriptor_length =
                  static_cast<uint16_t>(extra[off + 7 + 3 * k] | (extra[off + 8 + 3 * k] << 8));
            }
          }
        }
        off += len;
      }
    }
  }
  libusb_free_config_descriptor(cfg);
  if (best_score < 0) {
    return core::Error(name + ": no HID interface with an interrupt IN endpoint");
  }

  if (int rc = libusb_open(d.device, &d.handle); rc != 0) {
    d.handle = nullptr;
    return core::Error(fmt::format("{}: open: {}{}", name, usbError(rc),
                                   rc == LIBUSB_ERROR_ACCESS
                                       ? " (no permission on its /dev/bus/usb node: run as root "
                                         "or grant access with a udev rule)"
                                       : ""));
  }
  // usbhid (or hid-generic) usually owns the interface; take it over for the time it is open and
  // give it back on close.
  if (libusb_kernel_driver_active(d.handle, d.interface_number) == 1) {
    if (int rc = libusb_detach_kernel_driver(d.handle, d.interface_number); rc != 0) {
      return core::Error(fmt::format("{}: detaching the kernel driver of interface {}: {}", name,
                                     d.interface_number, usbError(rc)));
    }
    d.detached_kernel_driver = true;
  }
  if (int rc = libusb_claim_interface(d.handle, d.interface_number); rc != 0) {
    return core::Error(
        fmt::format("{}: claiming interface {}: {}", name, d.interface_number, usbError(rc)));
  }
  d.claimed = true;

  d.interrupt = libusb_alloc_transfer(0);
  d.control = libusb_alloc_transfer(0);
  if (d.interrupt == nullptr || d.control == nullptr) return core::Error(name + ": out of memory");

  if (d.absolute) {
    const uint16_t length =
        d.report_descriptor_length ? d.report_descriptor_length : kMaxReportDescriptor;
    submitControl(d, kRequestInStandardInterface, LIBUSB_REQUEST_GET_DESCRIPTOR,
                  uint16_t{kHidReportDescriptorType} << 8,
                  static_cast<uint16_t>(d.interface_number), length,
                  [this](Device& dev, libusb_transfer& t) { afterReportDescriptor(dev, t); });
  } else {
    // Boot protocol makes the report layout the fixed one of Appendix B.2, whatever the device's
    // report protocol would be (section 7.2.6).
    submitControl(d, kRequestOutClassInterface, kHidRequestSetProtocol, kHidBootProtocol,
                  static_cast<uint16_t>(d.interface_number), 0,
                  [this](Device& dev, libusb_transfer& t) { afterSetProtocol(dev, t); });
  }
  return {};
}

void PointerService::Impl::submitControl(Device& d, uint8_t request_type, uint8_t request,
                                         uint16_t value, uint16_t index, uint16_t length,
                                         std::function<void(Device&, libusb_transfer&)> done) {
  d.control_buffer.assign(LIBUSB_CONTROL_SETUP_SIZE + length, 0);
  libusb_fill_control_setup(d.control_buffer.data(), request_type, request, value, index, length);
  libusb_fill_control_transfer(d.control, d.handle, d.control_buffer.data(), &Impl::onControlDone,
                               &d, kControlTimeoutMs);
  d.control_done = std::move(done);
  if (int rc = libusb_submit_transfer(d.control); rc != 0) {
    if (rc == LIBUSB_ERROR_NO_DEVICE) {
      close(d, /*lost=*/true);
    } else {
      fail(d, fmt::format("{:04x}:{:04x}: control request {:#x}: {}", d.config.vendor_id(),
                          d.config.product_id(), request, usbError(rc)));
    }
    return;
  }
  d.control_in_flight = true;
}

void LIBUSB_CALL PointerService::Impl::onControlDone(libusb_transfer* transfer) {
  auto& d = *static_cast<Device*>(transfer->user_data);
  d.control_in_flight = false;
  Impl& impl = *d.impl;
  if (d.closing) {
    impl.finishIfIdle(d);
    return;
  }
  auto done = std::move(d.control_done);
  d.control_done = nullptr;
  if (done) done(d, *transfer);
}

void PointerService::Impl::afterSetProtocol(Device& d, libusb_transfer& t) {
  if (t.status == LIBUSB_TRANSFER_NO_DEVICE) return close(d, /*lost=*/true);
  if (t.status != LIBUSB_TRANSFER_COMPLETED) {
    // Not fatal: a mouse whose interface is not a boot interface may stall SET_PROTOCOL, and many
    // report-protocol mice send the boot layout anyway. Malformed reports will show it.
    log_.log(core::LogLevel::kWarn,
             fmt::format("usb: device {}: SET_PROTOCOL(boot) failed (status {}); reading reports "
                         "as boot-protocol anyway",
                         d.config.device_id(), static_cast<int>(t.status)));
  }
  d.mouse.emplace(geometry_, d.config.pixels_per_count());
  startStreaming(d);
}

void PointerService::Impl::afterReportDescriptor(Device& d, libusb_transfer& t) {
  if (t.status == LIBUSB_TRANSFER_NO_DEVICE) return close(d, /*lost=*/true);
  if (t.status != LIBUSB_TRANSFER_COMPLETED) {
    return fail(d, fmt::format("device {}: reading the report descriptor failed (status {})",
                               d.config.device_id(), static_cast<int>(t.status)));
  }
  auto layout = parseAbsolutePointerLayout(std::span<const uint8_t>(
      libusb_control_transfer_get_data(&t), static_cast<size_t>(t.actual_length)));
  if (!layout) {
    return fail(d, fmt::format("device {}: {}", d.config.device_id(), layout.error().message()));
  }
  d.layout = std::move(*layout);
  d.buffer_size = std::max<int>(d.buffer_size, static_cast<int>(d.layout.report_bytes));
  startStreaming(d);
}

void PointerService::Impl::startStreaming(Device& d) {
  d.interrupt_buffer.assign(static_cast<size_t>(d.buffer_size), 0);
  // No timeout: a pointer that is not moved sends nothing, which is not an error.
  libusb_fill_interrupt_transfer(d.interrupt, d.handle, d.endpoint, d.interrupt_buffer.data(),
                                 d.buffer_size, &Impl::onInterruptDone, &d, 0);
  if (int rc = libusb_submit_transfer(d.interrupt); rc != 0) {
    if (rc == LIBUSB_ERROR_NO_DEVICE) return close(d, /*lost=*/true);
    return fail(d, fmt::format("device {}: submitting the interrupt transfer: {}",
                               d.config.device_id(), usbError(rc)));
  }
  d.interrupt_in_flight = true;
  d.streaming = true;
  ++counters_.arrivals;
  MW_INFO("usb: device {} ({:04x}:{:04x}, {}) open, interface {} endpoint {:#04x}",
          d.config.device_id(), d.config.vendor_id(), d.config.product_id(),
          d.absolute ? "absolute pointer" : "boot mouse", d.interface_number, d.endpoint);
  if (callbacks_.on_presence) callbacks_.on_presence(d.config.device_id(), true);
}

void PointerService::Impl::submitInterrupt(Device& d) {
  if (int rc = libusb_submit_transfer(d.interrupt); rc != 0) {
    ++counters_.transfer_errors;
    if (rc == LIBUSB_ERROR_NO_DEVICE) return close(d, /*lost=*/true);
    log_.log(core::LogLevel::kWarn,
             fmt::format("usb: device {}: resubmitting: {}", d.config.device_id(), usbError(rc)));
    return scheduleRetry(d);
  }
  d.interrupt_in_flight = true;
}

void LIBUSB_CALL PointerService::Impl::onInterruptDone(libusb_transfer* transfer) {
  auto& d = *static_cast<Device*>(transfer->user_data);
  d.interrupt_in_flight = false;
  d.impl->interruptDone(d, *transfer);
}

void PointerService::Impl::interruptDone(Device& d, libusb_transfer& t) {
  if (d.closing) return finishIfIdle(d);
  switch (t.status) {
    case LIBUSB_TRANSFER_COMPLETED:
      d.backoff = kFirstBackoff;
      d.stalled = false;
      deliver(d, std::span<const uint8_t>(t.buffer, static_cast<size_t>(t.actual_length)));
      if (!d.closing) submitInterrupt(d);
      return;
    case LIBUSB_TRANSFER_NO_DEVICE:
      ++counters_.transfer_errors;
      return close(d, /*lost=*/true);
    case LIBUSB_TRANSFER_STALL:
      // The endpoint halted: clear the halt, then read again (USB 2.0 section 8.5.3.4, 9.4.5).
      ++counters_.transfer_errors;
      d.stalled = true;
      log_.log(core::LogLevel::kWarn,
               fmt::format("usb: device {}: endpoint {:#04x} stalled; clearing the halt",
                           d.config.device_id(), d.endpoint));
      return scheduleRetry(d);
    case LIBUSB_TRANSFER_CANCELLED:
      return;  // only we cancel, and only when closing
    default:   // ERROR (often the first sign of an unplug), TIMED_OUT, OVERFLOW
      ++counters_.transfer_errors;
      log_.log(core::LogLevel::kWarn,
               fmt::format("usb: device {}: interrupt transfer failed (status {}); retrying",
                           d.config.device_id(), static_cast<int>(t.status)));
      return scheduleRetry(d);
  }
}

void PointerService::Impl::deliver(Device& d, std::span<const uint8_t> report) {
  PointerUpdate update{d.config.device_id(), 0, 0, 0, net::wallClockUs()};
  if (d.absolute) {
    AbsoluteSample sample;
    switch (decodeAbsoluteReport(d.layout, report, sample)) {
      case ReportOutcome::kSample:
        update.gaze_x = sample.x;
        update.gaze_y = sample.y;
        update.buttons = sample.buttons;
        break;
      case ReportOutcome::kOtherReport:
        return;
      case ReportOutcome::kMalformed:
        ++counters_.malformed_reports;
        log_.log(core::LogLevel::kWarn,
                 fmt::format("usb: device {}: malformed report of {} bytes (layout needs {})",
                             d.config.device_id(), report.size(), d.layout.report_bytes));
        return;
    }
  } else {
    BootMouseReport mouse;
    if (!parseBootMouseReport(report, mouse)) {
      ++counters_.malformed_reports;
      log_.log(core::LogLevel::kWarn,
               fmt::format("usb: device {}: malformed boot report of {} bytes (needs 3)",
                           d.config.device_id(), report.size()));
      return;
    }
    d.mouse->apply(mouse);
    update.gaze_x = d.mouse->gazeX();
    update.gaze_y = d.mouse->gazeY();
    update.buttons = mouse.buttons;
  }
  ++counters_.reports;
  if (callbacks_.on_update) callbacks_.on_update(update);
}

void PointerService::Impl::scheduleRetry(Device& d) {
  d.retry_timer->start(d.backoff);
  d.backoff = std::min(d.backoff * 2, kMaxBackoff);
}

void PointerService::Impl::retry(Device& d) {
  if (d.closing) return;
  if (d.stalled) {
    // A synchronous ioctl (the kernel sends CLEAR_FEATURE(ENDPOINT_HALT) and resets the data
    // toggle); brief, and only after a stall.
    const int rc = libusb_clear_halt(d.handle, d.endpoint);
    if (rc == LIBUSB_ERROR_NO_DEVICE) return close(d, /*lost=*/true);
    if (rc != 0) {
      log_.log(core::LogLevel::kWarn, fmt::format("usb: device {}: clearing the halt: {}",
                                                  d.config.device_id(), usbError(rc)));
      return scheduleRetry(d);
    }
  }
  submitInterrupt(d);
}

void PointerService::Impl::fail(Device& d, const std::string& why) {
  log_.log(core::LogLevel::kWarn,
           fmt::format("usb: {}; the device is ignored until it is plugged in again", why));
  failed_.insert(libusb_ref_device(d.device));
  close(d, /*lost=*/false);
}

void PointerService::Impl::close(Device& d, bool lost) {
  if (d.closing) return;
  d.closing = true;
  d.lost = lost;
  d.retry_timer->stop();
  if (d.interrupt_in_flight) libusb_cancel_transfer(d.interrupt);
  if (d.control_in_flight) libusb_cancel_transfer(d.control);
  finishIfIdle(d);
}

void PointerService::Impl::finishIfIdle(Device& d) {
  if (!d.idle()) return;  // the cancelled transfers' callbacks come back here
  // libusb_close() takes libusb's event lock, which a transfer callback already holds: release
  // the device from the loop, outside libusb's event handling.
  d.finished = true;
  if (!tearing_down_) finish_timer_.start(microseconds(0));
}

void PointerService::Impl::finalizeFinished() {
  std::vector<libusb_device*> done;
  for (const auto& [dev, d] : devices_) {
    if (d->finished) done.push_back(dev);
  }
  for (libusb_device* dev : done) {
    Device& d = *devices_.at(dev);
    const bool was_streaming = d.streaming;
    const uint32_t id = d.config.device_id();
    if (d.handle) {
      if (d.claimed) libusb_release_interface(d.handle, d.interface_number);
      if (d.detached_kernel_driver && !d.lost) {
        libusb_attach_kernel_driver(d.handle, d.interface_number);
      }
      libusb_close(d.handle);
    }
    if (d.interrupt) libusb_free_transfer(d.interrupt);
    if (d.control) libusb_free_transfer(d.control);
    devices_.erase(dev);  // destroys d
    libusb_unref_device(dev);
    if (was_streaming && !tearing_down_) {
      ++counters_.removals;
      MW_INFO("usb: device {} closed", id);
      if (callbacks_.on_presence) callbacks_.on_presence(id, false);
    }
  }
}

// ---- start and teardown ----------------------------------------------------------------------

core::Status PointerService::Impl::start(const PointerService::Options& options) {
  if (int rc = libusb_init(&ctx_); rc != 0) {
    ctx_ = nullptr;
    return core::Error(fmt::format("usb: libusb_init: {}", usbError(rc)));
  }
  libusb_set_option(ctx_, LIBUSB_OPTION_LOG_LEVEL, LIBUSB_LOG_LEVEL_WARNING);
  const libusb_pollfd** fds = libusb_get_pollfds(ctx_);
  if (fds == nullptr) return core::Error("usb: libusb cannot give its file descriptors");
  for (const libusb_pollfd** p = fds; *p != nullptr; ++p) watchFd((*p)->fd, (*p)->events);
  libusb_free_pollfds(fds);
  libusb_set_pollfd_notifiers(ctx_, &Impl::onPollfdAdded, &Impl::onPollfdRemoved, this);

  hotplug_ = !options.force_rescan && libusb_has_capability(LIBUSB_CAP_HAS_HOTPLUG);
  if (hotplug_) {
    const int rc = libusb_hotplug_register_callback(
        ctx_, LIBUSB_HOTPLUG_EVENT_DEVICE_ARRIVED | LIBUSB_HOTPLUG_EVENT_DEVICE_LEFT,
        LIBUSB_HOTPLUG_ENUMERATE, LIBUSB_HOTPLUG_MATCH_ANY, LIBUSB_HOTPLUG_MATCH_ANY,
        LIBUSB_HOTPLUG_MATCH_ANY, &Impl::onHotplug, this, &hotplug_handle_);
    if (rc != 0) {
      MW_WARN("usb: hotplug registration failed ({}); re-enumerating every {} ms instead",
              usbError(rc), options.rescan_period.count());
      hotplug_ = false;
    }
  }
  if (!hotplug_) {
    rescan();
    rescan_timer_.startPeriodic(options.rescan_period);
  }
  MW_INFO("usb: {} pointer(s) configured; {}", pointers_.size(),
          hotplug_ ? "hotplug through libusb" : "periodic re-enumeration");
  armTimeout();
  return {};
}

PointerService::Impl::~Impl() {
  tearing_down_ = true;
  rescan_timer_.stop();
  pending_timer_.stop();
  if (ctx_ == nullptr) return;
  if (hotplug_) libusb_hotplug_deregister_callback(ctx_, hotplug_handle_);
  std::vector<Device*> open;
  for (auto& [dev, d] : devices_) open.push_back(d.get());
  for (Device* d : open) close(*d, /*lost=*/false);
  finish_timer_.stop();
  finalizeFinished();
  // Cancelled transfers complete on libusb's event handling; wait for them, bounded.
  const int64_t deadline = net::nowUs() + int64_t{kTeardownWaitMs} * 1000;
  while (!devices_.empty() && net::nowUs() < deadline) {
    timeval tv{0, 10000};
    libusb_handle_events_timeout_completed(ctx_, &tv, nullptr);
    finalizeFinished();
  }
  if (!devices_.empty()) {
    MW_WARN("usb: {} device(s) did not return their transfers in time", devices_.size());
  }
  for (libusb_device* dev : pending_arrivals_) libusb_unref_device(dev);
  for (libusb_device* dev : pending_removals_) libusb_unref_device(dev);
  for (libusb_device* dev : failed_) libusb_unref_device(dev);
  libusb_set_pollfd_notifiers(ctx_, nullptr, nullptr, nullptr);
  fd_watchers_.clear();
  always_ready_timer_.stop();
  always_ready_fds_.clear();
  // Devices whose transfers never came back would be freed under libusb's feet; libusb_exit
  // reports them instead of crashing.
  libusb_exit(ctx_);
}

// ---- PointerService --------------------------------------------------------------------------

PointerService::PointerService(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
PointerService::~PointerService() = default;

core::Result<std::unique_ptr<PointerService>> PointerService::start(
    net::EventLoop& loop, std::span<const v1::UsbPointer> pointers,
    const wall::WallGeometry& geometry, PointerCallbacks callbacks) {
  return start(loop, pointers, geometry, std::move(callbacks), Options{});
}

core::Result<std::unique_ptr<PointerService>> PointerService::start(
    net::EventLoop& loop, std::span<const v1::UsbPointer> pointers,
    const wall::WallGeometry& geometry, PointerCallbacks callbacks, const Options& options) {
  if (core::Status st = wall::validateGeometry(geometry); !st) return st.error().context("usb");
  auto impl = std::make_unique<Impl>(loop, pointers, geometry, std::move(callbacks));
  if (core::Status st = impl->start(options); !st) return st.error();
  return std::unique_ptr<PointerService>(new PointerService(std::move(impl)));
}

PointerService::Counters PointerService::counters() const {
  return impl_->counters_;
}

std::vector<uint32_t> PointerService::presentDevices() const {
  return impl_->presentDevices();
}

}  // namespace metawall::usb
