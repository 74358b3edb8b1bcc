# libs/mesh: the triangle mesh every prep stage passes along, mesh file I/O (OpenMesh), volumes
# and marching cubes, synthetic data sets, LOD simplification (meshoptimizer, OpenMesh), the
# cluster LOD hierarchy, partitioning and the partition file format.
find_package(glm CONFIG REQUIRED)

add_library(metawall_mesh STATIC
  src/triangle_mesh.cpp
  src/mesh_io.cpp
  src/volume.cpp
  src/memory_estimate.cpp
  src/marching_cubes.cpp
  src/marching_cubes_tables.cpp
  src/synthetic.cpp
  src/simplify.cpp
  src/culling.cpp
  src/cluster_lod.cpp
  src/morton.cpp
  src/partitioner.cpp
  src/partition_file.cpp
)

target_include_directories(metawall_mesh PUBLIC include)
target_link_libraries(metawall_mesh
  PUBLIC metawall_core glm::glm
  PRIVATE meshoptimizer::meshoptimizer OpenMeshCore OpenMeshTools ZLIB::ZLIB fmt::fmt Threads::Threads)
# OpenMesh's headers use M_PI and friends.
target_compile_definitions(metawall_mesh PRIVATE _USE_MATH_DEFINES)

# The hot loops of extraction and of the synthetic fields are written to vectorize; -O3 lets GCC
# do it (RelWithDebInfo is -O2). Debug builds keep their own flags.
if(NOT CMAKE_BUILD_TYPE STREQUAL "Debug")
  set_source_files_properties(src/marching_cubes.cpp src/synthetic.cpp
    PROPERTIES COMPILE_OPTIONS "-O3")
endif()
