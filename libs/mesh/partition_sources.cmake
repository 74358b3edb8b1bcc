# Partitioning, Morton order and the partition file format (owned with their tests, see
# tests/unit/mesh/partition_tests.cmake). libs/mesh/CMakeLists.txt includes this file and adds
# ${METAWALL_MESH_PARTITION_SOURCES} to metawall_mesh, and links
# ${METAWALL_MESH_PARTITION_LINK_LIBRARIES} (PRIVATE is enough; the headers need only GLM and
# metawall/core/result.h).
set(METAWALL_MESH_PARTITION_SOURCES
  src/morton.cpp
  src/partitioner.cpp
  src/partition_file.cpp
)
set(METAWALL_MESH_PARTITION_LINK_LIBRARIES
  meshoptimizer::meshoptimizer
  ZLIB::ZLIB
  fmt::fmt
  Threads::Threads
)
