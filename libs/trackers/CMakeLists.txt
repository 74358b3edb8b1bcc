# libs/trackers: pure decoders of trackers' own protocols, for metawall-bridge (tools/bridge): a
# Pupil Labs Core surface message (msgpack) into gaze samples in normalized wall coordinates, and
# an OpenTrack "UDP over network" datagram into a head pose. No I/O; every way the bytes can be
# wrong is a drop reason the bridge counts (docs/ARCHITECTURE.md: bad input is dropped and
# counted, never fatal).
find_package(msgpack CONFIG REQUIRED)
add_library(metawall_trackers STATIC
  src/pupil_decoder.cpp
  src/opentrack_decoder.cpp
)
target_include_directories(metawall_trackers PUBLIC include)
target_link_libraries(metawall_trackers PUBLIC metawall_core metawall_wall PRIVATE msgpackc-cxx)
# The decoder needs none of msgpack's Boost adaptors.
target_compile_definitions(metawall_trackers PRIVATE MSGPACK_NO_BOOST)
