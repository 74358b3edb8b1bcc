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
add_subdirectory(libs/trackers)
add_subdirectory(tools/bridge)
add_subdirectory(libs/web)
add_subdirectory(daemons/webd)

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

# What `cmake --install` (and the Debian package, cmake/Packaging.cmake) puts on a wall node: the
# programs (the systemd units that `metawall-launch units` writes run them from
# CMAKE_INSTALL_FULL_BINDIR), the example walls, the deployment notes, the Debian copyright file
# and lintian overrides, and below the packaged units, udev rule, sysusers.d entry, man pages and
# Debian changelog.
install(TARGETS metawall-stated metawall-renderd metawall-compositord metawall-prep metawall-launch
                metawall-ctl metawall-handheld metawall-bridge metawall-webd
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY deploy/walls/ DESTINATION ${CMAKE_INSTALL_DATADIR}/metawall/walls)
install(FILES tools/launch/plot_frames.py DESTINATION ${CMAKE_INSTALL_DATADIR}/metawall)
install(FILES deploy/systemd/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR} RENAME systemd.md)
install(FILES deploy/debian/copyright DESTINATION ${CMAKE_INSTALL_DOCDIR})
# The lintian overrides (each kept tag says why in the file) where lintian looks for them.
install(FILES deploy/debian/lintian-overrides DESTINATION ${CMAKE_INSTALL_DATADIR}/lintian/overrides
        RENAME metawall)

# The packaged defaults: the daemon units and metawall.target in lib/systemd/system, the udev rule
# that gives marked USB pointers to group metawall-usb in lib/udev/rules.d and that group's
# sysusers.d entry. They are rendered at install time for the prefix of that install (/usr under
# CPack) by the same code as `metawall-launch units` (launch::packagedUnits, run through
# metawall_packaged_units), so that the package's units and a node's own never drift apart. "lib",
# not CMAKE_INSTALL_LIBDIR: systemd, udev and sysusers read /usr/lib/..., never a multiarch
# directory. Also here: the man pages and the Debian changelog, gzipped (-9n: no name or time
# stamp in them, so that the package is reproducible) as Debian installs them.
set(_mw_man_pages metawall-stated.8 metawall-renderd.8 metawall-compositord.8 metawall-prep.1
                  metawall-launch.1 metawall-ctl.1 metawall-handheld.1 metawall-wall.5
                  metawall-bridge.1 metawall-webd.1)
list(TRANSFORM _mw_man_pages PREPEND ${PROJECT_SOURCE_DIR}/docs/man/ OUTPUT_VARIABLE _mw_man_paths)
install(CODE "
set(_mw_packaged_units \"$<TARGET_FILE:metawall_packaged_units>\")
set(_mw_scratch \"${CMAKE_BINARY_DIR}/install-scratch\")
set(_mw_man_paths \"${_mw_man_paths}\")
set(_mw_changelog \"${PROJECT_SOURCE_DIR}/deploy/debian/changelog\")
set(_mw_docdir \"${CMAKE_INSTALL_DOCDIR}\")
set(_mw_mandir \"${CMAKE_INSTALL_MANDIR}\")
")
install(CODE [[
  # Its own scratch directory: make package and a test's cpack may install at the same time.
  string(RANDOM LENGTH 12 _mw_run)
  set(_mw_out "${_mw_scratch}/${_mw_run}")
  get_filename_component(_mw_prefix "${CMAKE_INSTALL_PREFIX}" ABSOLUTE)
  execute_process(COMMAND "${_mw_packaged_units}" "${_mw_prefix}" "${_mw_out}"
                  RESULT_VARIABLE _mw_rc OUTPUT_QUIET)
  if(NOT _mw_rc EQUAL 0)
    message(FATAL_ERROR "metawall_packaged_units ${_mw_prefix} failed: ${_mw_rc}")
  endif()
  foreach(_mw_dir lib/systemd/system lib/udev/rules.d lib/sysusers.d)
    file(GLOB _mw_files "${_mw_out}/${_mw_dir}/*")
    file(INSTALL DESTINATION "${CMAKE_INSTALL_PREFIX}/${_mw_dir}" TYPE FILE FILES ${_mw_files}
         PERMISSIONS OWNER_READ OWNER_WRITE GROUP_READ WORLD_READ)
  endforeach()
  foreach(_mw_page IN LISTS _mw_man_paths)
    get_filename_component(_mw_name "${_mw_page}" NAME)
    string(REGEX MATCH "[0-9]$" _mw_section "${_mw_name}")
    execute_process(COMMAND gzip -9n -c "${_mw_page}" OUTPUT_FILE "${_mw_out}/${_mw_name}.gz"
                    RESULT_VARIABLE _mw_rc)
    if(NOT _mw_rc EQUAL 0)
      message(FATAL_ERROR "gzip ${_mw_page} failed: ${_mw_rc}")
    endif()
    file(INSTALL DESTINATION "${CMAKE_INSTALL_PREFIX}/${_mw_mandir}/man${_mw_section}" TYPE FILE
         FILES "${_mw_out}/${_mw_name}.gz" PERMISSIONS OWNER_READ OWNER_WRITE GROUP_READ WORLD_READ)
  endforeach()
  execute_process(COMMAND gzip -9n -c "${_mw_changelog}"
                  OUTPUT_FILE "${_mw_out}/changelog.Debian.gz" RESULT_VARIABLE _mw_rc)
  if(NOT _mw_rc EQUAL 0)
    message(FATAL_ERROR "gzip ${_mw_changelog} failed: ${_mw_rc}")
  endif()
  file(INSTALL DESTINATION "${CMAKE_INSTALL_PREFIX}/${_mw_docdir}" TYPE FILE
       FILES "${_mw_out}/changelog.Debian.gz" PERMISSIONS OWNER_READ OWNER_WRITE GROUP_READ WORLD_READ)
  file(REMOVE_RECURSE "${_mw_out}")
]])

# The Debian package of these install rules (make package).
include(Packaging)
