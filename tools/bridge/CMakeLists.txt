# metawall-bridge: one process per tracker, turning the tracker's own protocol into numbered,
# signed HandheldPackets to metawall-stated (the decoders are libs/trackers'): Pupil Labs Core
# through ZeroMQ (libzmq's C API) and msgpack, OpenTrack's UDP output.
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZMQ REQUIRED IMPORTED_TARGET libzmq)
find_package(CLI11 CONFIG REQUIRED)

add_executable(metawall-bridge main.cpp src/bridge_sender.cpp src/pupil_source.cpp)
target_include_directories(metawall-bridge PRIVATE src)
target_link_libraries(metawall-bridge PRIVATE metawall_trackers metawall_handheld metawall_state
  metawall_daemon metawall_net metawall_wall metawall_auth metawall_core metawall_proto
  PkgConfig::ZMQ CLI11::CLI11 fmt::fmt Threads::Threads)
