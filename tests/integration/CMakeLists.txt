# Tests that run the programs as real processes.
add_library(metawall_test_process STATIC run_program.cpp)
# The harnesses make stream keys and speak the stream handshake (libs/auth).
target_link_libraries(metawall_test_process PUBLIC metawall_daemon metawall_auth)
target_include_directories(metawall_test_process PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}
  ${PROJECT_SOURCE_DIR}/tests/support)
target_compile_definitions(metawall_test_process PUBLIC METAWALL_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
  METAWALL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(metawall_prep_cli_tests prep_cli_test.cpp)
target_link_libraries(metawall_prep_cli_tests PRIVATE metawall_test_process metawall_mesh fmt::fmt
  GTest::gtest_main)
add_dependencies(metawall_prep_cli_tests metawall-prep metawall-renderd metawall-launch)
gtest_discover_tests(metawall_prep_cli_tests PROPERTIES TIMEOUT 300)
add_subdirectory(compositord)
add_subdirectory(stated)
add_subdirectory(usb)
add_subdirectory(handheld)
add_subdirectory(renderd)
add_subdirectory(launch)
add_subdirectory(stack)
add_subdirectory(bridge)
add_subdirectory(webd)

# cmake --install puts the programs, walls and notes where a wall node expects them.
add_test(NAME install.ProgramsWallsAndNotesLandUnderThePrefix
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/install_test.sh ${CMAKE_BINARY_DIR})
set_tests_properties(install.ProgramsWallsAndNotesLandUnderThePrefix PROPERTIES TIMEOUT 120
  LABELS integration)

# The README's deployment walk-through for every node of deploy/walls/lab-3x3.textproto, each node
# installed into a directory of its own and checked with metawall-launch units --check.
add_test(NAME deployment.EveryNodeOfTheLabWallChecksAfterTheWalkThrough
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deployment_test.sh ${CMAKE_BINARY_DIR}
                 ${PROJECT_SOURCE_DIR})
set_tests_properties(deployment.EveryNodeOfTheLabWallChecksAfterTheWalkThrough PROPERTIES
  TIMEOUT 300 LABELS integration)

# The Debian package (make package) holds what the install rules put under /usr, lintian finds
# nothing it does not explain, its units verify and its man pages cover every option.
add_test(NAME package.DebIsLintianCleanAndItsUnitsVerify
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/package_test.sh ${CMAKE_BINARY_DIR})
set_tests_properties(package.DebIsLintianCleanAndItsUnitsVerify PROPERTIES TIMEOUT 180
  LABELS integration)
