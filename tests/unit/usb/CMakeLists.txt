# Pure report parsing of libs/usb (no libusb, no umockdev); the libusb adapter is tested under
# umockdev in tests/integration/usb.
add_executable(metawall_usb_tests
  boot_mouse_test.cpp
  hid_descriptor_test.cpp
)
target_link_libraries(metawall_usb_tests PRIVATE metawall_usb GTest::gtest_main)
gtest_discover_tests(metawall_usb_tests TEST_PREFIX "usb." PROPERTIES TIMEOUT 60)
