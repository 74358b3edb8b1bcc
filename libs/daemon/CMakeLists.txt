# libs/daemon: the shell every daemon is a thin loop inside (signals, /metrics, the port file,
# the systemd watchdog and readiness) and main()'s command line and exit codes. Links net (the
# loop); nothing below links it.
find_package(CLI11 CONFIG REQUIRED)
add_library(metawall_daemon STATIC
  src/command_line.cpp
  src/daemon_shell.cpp
  src/port_file.cpp
)
target_include_directories(metawall_daemon PUBLIC include)
target_link_libraries(metawall_daemon
  PUBLIC metawall_core metawall_net CLI11::CLI11
  PRIVATE fmt::fmt)
