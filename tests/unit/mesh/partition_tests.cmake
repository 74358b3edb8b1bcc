# Tests of the partitioner and the partition file (libs/mesh/partition_sources.cmake).
# tests/unit/mesh/CMakeLists.txt includes this file and adds ${METAWALL_MESH_PARTITION_TESTS} to
# the mesh test binary; partition_file_test.cpp also calls zlib's crc32 directly (ZLIB::ZLIB).
set(METAWALL_MESH_PARTITION_TESTS
  partition_test.cpp
  partition_file_test.cpp
)
