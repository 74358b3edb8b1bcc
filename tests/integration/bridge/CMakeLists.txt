# metawall-bridge as a real process between a fake tracker and a real metawall-stated on
# 127.0.0.1: a fake Pupil Capture in Python (fake_pupil_capture.py: pyzmq + msgpack, Debian's
# python3-zmq and python3-msgpack, hence /usr/bin/python3), raw OpenTrack datagrams from the test,
# the snapshot through QueryClient, the bridge's /metrics over HTTP; and its systemd unit as
# installed, through systemd-analyze verify.
find_program(METAWALL_SYSTEM_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT METAWALL_SYSTEM_PYTHON3)
  set(METAWALL_SYSTEM_PYTHON3 /usr/bin/python3)
endif()
add_executable(metawall_bridge_integration_tests bridge_test.cpp
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord/compositord_harness.cpp)
target_include_directories(metawall_bridge_integration_tests PRIVATE
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord)
target_compile_definitions(metawall_bridge_integration_tests PRIVATE
  METAWALL_PYTHON3="${METAWALL_SYSTEM_PYTHON3}"
  METAWALL_FAKE_PUPIL="${CMAKE_CURRENT_SOURCE_DIR}/fake_pupil_capture.py")
target_link_libraries(metawall_bridge_integration_tests PRIVATE metawall_test_process
  metawall_state metawall_state_client metawall_auth metawall_net metawall_core metawall_pixels
  metawall_wall metawall_proto fmt::fmt GTest::gtest_main)
add_dependencies(metawall_bridge_integration_tests metawall-bridge metawall-stated)
gtest_discover_tests(metawall_bridge_integration_tests TEST_PREFIX "bridge."
  PROPERTIES TIMEOUT 60 LABELS integration)

# The unit as the package installs it (the units generator's packaged defaults), verified.
add_test(NAME bridge.UnitTemplateVerifies
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/unit_verify_test.sh
                 $<TARGET_FILE:metawall_packaged_units> $<TARGET_FILE:metawall-bridge>)
set_tests_properties(bridge.UnitTemplateVerifies PROPERTIES TIMEOUT 60 LABELS integration)
