# libs/net: the libevent layer every daemon is a thin loop around: event loop, timers, fd
# watchers, signals, UDP ingest, length-prefixed protobuf streams, /metrics, sd_notify and the
# watchdog. Links core; the other libraries reach libevent only through it.
find_package(PkgConfig REQUIRED)
# GLOBAL: these imported targets travel in metawall_net's link interface to other directories.
pkg_check_modules(LIBEVENT REQUIRED IMPORTED_TARGET GLOBAL libevent_core libevent_pthreads)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET GLOBAL libsystemd)

add_library(metawall_net STATIC
  src/acceptor.cpp
  src/address.cpp
  src/blocking_framed_client.cpp
  src/event_loop.cpp
  src/framed_stream.cpp
  src/metrics.cpp
  src/metrics_server.cpp
  src/reconnector.cpp
  src/systemd.cpp
  src/udp_socket.cpp
)
target_include_directories(metawall_net PUBLIC include)
target_link_libraries(metawall_net
  PUBLIC metawall_core protobuf::libprotobuf
  PRIVATE PkgConfig::LIBEVENT PkgConfig::SYSTEMD)
