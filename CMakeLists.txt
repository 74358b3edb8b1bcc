cmake_minimum_required(VERSION 3.25)
# RelWithDebInfo (the default build) with line tables only (-g1): backtraces, sanitizer reports
# and profiles keep their file:line, and the build takes a quarter less time than with full -g
# (variables for a debugger: BUILDTYPE=Debug, or set these in CMAKE_ARGS).
set(CMAKE_C_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG" CACHE STRING "RelWithDebInfo C flags")
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG" CACHE STRING "RelWithDebInfo C++ flags")
project(metawall VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(METAWALL_WERROR "Treat compiler warnings as errors (CI turns this on)" OFF)
option(METAWALL_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(BUILD_TESTING "Build the tests, fuzz replays and benchmarks (make test needs them)" ON)
option(METAWALL_FUZZ "Build libFuzzer targets with clang (make fuzz)" OFF)
include(GNUInstallDirs)
list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)

# Warnings and sanitizers of every target of ours, in one place: metawall_build_flags is linked
# into each library and program below (metawall_use_build_flags at the end of this file), never
# into the third-party code they compile or import.
add_library(metawall_build_flags INTERFACE)
target_compile_options(metawall_build_flags INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor $<$<BOOL:${METAWALL_WERROR}>:-Werror>)
if(METAWALL_FUZZ)
  # Coverage instrumentation for the libraries under test; the fuzz binaries add the driver.
  target_compile_options(metawall_build_flags INTERFACE
    -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  target_link_options(metawall_build_flags INTERFACE -fsanitize=address,undefined)
endif()
if(METAWALL_SANITIZE)
  # Without UBSan's vptr check: it probes memory through a pipe, so in the tests that use up every
  # descriptor on purpose (a daemon at EMFILE) each virtual call reads as "invalid vptr".
  target_compile_options(metawall_build_flags INTERFACE
    -fsanitize=address,undefined -fno-sanitize=vptr -fno-omit-frame-pointer
    -fno-sanitize-recover=undefined)
  target_link_options(metawall_build_flags INTERFACE -fsanitize=address,undefined)
endif()

find_package(Threads REQUIRED)
find_package(Protobuf 3.21 REQUIRED)
find_package(OpenMesh REQUIRED)
find_package(meshoptimizer REQUIRED)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)
find_package(fmt REQUIRED)

add_compile_definitions(METAWALL_VERSION="${PROJECT_VERSION}")

add_subdirectory(proto)
add_subdirectory(libs/core)
add_subdirectory(libs/auth)
add_subdirectory(libs/net)
add_subdirectory(libs/daemon)
add_subdirectory(libs/wall)
add_subdirectory(libs/mesh)
add_subdirectory(libs/dataset)
add_subdirectory(libs/pixels)
add_subdirectory(libs/pacing)
add_subdirectory(libs/scanout)
add_subdirectory(tools/prep)
add_subdirectory(daemons/compositord)
add_subdirectory(libs/state)
add_subdirectory(libs/usb)
add_subdirectory(libs/render)
add_subdirectory(daemons/stated)
add_subdirectory(daemons/renderd)
add_subdirectory(tools/ctl)
add_subdirectory(tools/launch)
add_subdirectory(handheld)

if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()

# Every target defined in this tree gets the build flags above.
function(metawall_use_build_flags dir)
  get_property(targets DIRECTORY ${dir} PROPERTY BUILDSYSTEM_TARGETS)
  foreach(t IN LISTS targets)
    get_target_property(type ${t} TYPE)
    if(type MATCHES "^(STATIC_LIBRARY|SHARED_LIBRARY|OBJECT_LIBRARY|EXECUTABLE)$")
      target_link_libraries(${t} PRIVATE metawall_build_flags)
    endif()
  endforeach()
  get_property(subdirs DIRECTORY ${dir} PROPERTY SUBDIRECTORIES)
  foreach(d IN LISTS subdirs)
    metawall_use_build_flags(${d})
  endforeach()
endfunction()
metawall_use_build_flags(${PROJECT_SOURCE_DIR})

# What `cmake --install` puts on a wall node: the programs (the systemd units that
# `metawall-launch units` writes run them from CMAKE_INSTALL_FULL_BINDIR), the example walls and
# the deployment notes.
install(TARGETS metawall-stated metawall-renderd metawall-compositord metawall-prep metawall-launch
                metawall-ctl metawall-handheld
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY deploy/walls/ DESTINATION ${CMAKE_INSTALL_DATADIR}/metawall/walls)
install(FILES tools/launch/plot_frames.py DESTINATION ${CMAKE_INSTALL_DATADIR}/metawall)
install(FILES deploy/systemd/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR} RENAME systemd.md)
