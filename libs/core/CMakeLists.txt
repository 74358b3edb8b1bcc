# libs/core: the plain base every other target links (docs/ARCHITECTURE.md "Libraries"): errors
# (Result), logging, exit codes and small pure utilities (text and HOST:PORT parsing, integer
# division, parallelFor, atomic file writes). It links nothing of the project and no protobuf.
add_library(metawall_core STATIC
  src/file_io.cpp
  src/host_port.cpp
  src/log.cpp
  src/text.cpp
)
target_include_directories(metawall_core PUBLIC include)
target_link_libraries(metawall_core PUBLIC fmt::fmt Threads::Threads)
