# tests of libs/mesh: one binary with the tests of geometry, I/O, volumes, extraction, synthetic
# data sets, simplification, the cluster LOD hierarchy, partitioning and the partition format.
set(METAWALL_MESH_TESTS
  geometry_test.cpp
  mesh_io_test.cpp
  gltf_reader_test.cpp
  volume_test.cpp
  dicom_series_test.cpp
  image_stack_test.cpp
  memory_estimate_test.cpp
  marching_cubes_test.cpp
  synthetic_test.cpp
  simplify_test.cpp
  cluster_lod_test.cpp
  partition_test.cpp
  partition_file_test.cpp
  partition_merge_test.cpp
  colour_test.cpp
)

add_executable(metawall_mesh_tests ${METAWALL_MESH_TESTS})
# ZLIB: the volume tests write gzip NRRDs and partition_file_test.cpp calls crc32 directly.
target_link_libraries(metawall_mesh_tests PRIVATE metawall_mesh ZLIB::ZLIB GTest::gtest_main)
# The prefix makes `ctest -R '^mesh\.'` select exactly these tests.
gtest_discover_tests(metawall_mesh_tests TEST_PREFIX "mesh.")
target_include_directories(metawall_mesh_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
