# libs/usb: USB HID pointers (boot-protocol mice, absolute tablets / digitizers) read through
# libusb 1.0 on the net event loop (its fds through net::FdWatcher). The report parsing
# (hid_descriptor, boot_mouse, mouse_integrator) is pure and unit-tested on its own;
# pointer_service is the libusb adapter.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET GLOBAL libusb-1.0)

add_library(metawall_usb STATIC
  src/hid_descriptor.cpp
  src/boot_mouse.cpp
  src/pointer_service.cpp
)
target_include_directories(metawall_usb PUBLIC include)
target_link_libraries(metawall_usb
  PUBLIC metawall_net metawall_wall metawall_proto metawall_core
  PRIVATE PkgConfig::LIBUSB)
