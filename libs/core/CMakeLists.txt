# libs/core: errors (Result), logging, wall-file loading and validation.
add_library(metawall_core STATIC
  src/log.cpp
  src/wall_file.cpp
)
target_include_directories(metawall_core PUBLIC include)
target_link_libraries(metawall_core PUBLIC fmt::fmt metawall_proto Threads::Threads)
