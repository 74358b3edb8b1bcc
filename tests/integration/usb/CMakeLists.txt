# libs/usb against the real libusb, with USB HID devices emulated by umockdev (usbdevfs ioctls
# answered by usb_testbed.cpp). The test binaries re-execute themselves under
# libumockdev-preload, so they run unprivileged and headless like any other test.
find_package(PkgConfig REQUIRED)
pkg_check_modules(UMOCKDEV REQUIRED IMPORTED_TARGET umockdev-1.0)

add_library(metawall_usb_testbed STATIC usb_testbed.cpp)
target_include_directories(metawall_usb_testbed PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(metawall_usb_testbed PUBLIC PkgConfig::UMOCKDEV fmt::fmt)

add_executable(metawall_usb_pointer_tests pointer_service_test.cpp)
target_include_directories(metawall_usb_pointer_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/unit/usb)
target_link_libraries(metawall_usb_pointer_tests PRIVATE metawall_usb metawall_usb_testbed
  GTest::gtest)
# Each test is its own process with its own testbed directory, so they may run in parallel.
gtest_discover_tests(metawall_usb_pointer_tests TEST_PREFIX "usb_umockdev."
  DISCOVERY_MODE PRE_TEST PROPERTIES TIMEOUT 60)

# metawall-stated as a real process under umockdev (it inherits the preload and UMOCKDEV_DIR from
# the test), read back through its query endpoint.
if(TARGET metawall-stated AND TARGET metawall_state)
  add_executable(metawall_usb_stated_tests stated_usb_test.cpp
    ${PROJECT_SOURCE_DIR}/tests/integration/compositord/compositord_harness.cpp)
  target_include_directories(metawall_usb_stated_tests PRIVATE
    ${PROJECT_SOURCE_DIR}/tests/integration/compositord ${PROJECT_SOURCE_DIR}/tests/unit/usb)
  target_link_libraries(metawall_usb_stated_tests PRIVATE metawall_usb_testbed
    metawall_test_process metawall_state metawall_state_client metawall_core metawall_pixels metawall_wall
    metawall_proto fmt::fmt GTest::gtest)
  add_dependencies(metawall_usb_stated_tests metawall-stated metawall-ctl)
  gtest_discover_tests(metawall_usb_stated_tests TEST_PREFIX "usb_stated."
    DISCOVERY_MODE PRE_TEST PROPERTIES TIMEOUT 90 LABELS integration)
endif()
