# libs/mesh: the triangle mesh every prep stage passes along, mesh file I/O (OpenMesh), volumes
# and marching cubes, synthetic data sets, LOD simplification (meshoptimizer, OpenMesh), the
# cluster LOD hierarchy, partitioning and the partition file format.
find_package(glm CONFIG REQUIRED)
# GDCM (Debian libgdcm-dev) reads DICOM series. Its GDCMConfig.cmake imports the gdcm command-line
# tools too, which are in another package (libgdcm-tools), and prints a page of warnings where
# they are missing; the libraries and headers are found directly instead.
find_path(METAWALL_GDCM_INCLUDE_DIR gdcmImageReader.h PATH_SUFFIXES gdcm-3.0 REQUIRED)
foreach(lib gdcmMSFF gdcmIOD gdcmDSED gdcmDICT gdcmCommon)
  find_library(METAWALL_${lib}_LIBRARY ${lib} REQUIRED)
  list(APPEND METAWALL_GDCM_LIBRARIES ${METAWALL_${lib}_LIBRARY})
endforeach()
add_library(metawall_gdcm INTERFACE IMPORTED)
target_include_directories(metawall_gdcm SYSTEM INTERFACE ${METAWALL_GDCM_INCLUDE_DIR})
target_link_libraries(metawall_gdcm INTERFACE ${METAWALL_GDCM_LIBRARIES})
# libtiff (libtiff-dev) reads TIFF image stacks; libpng (found at the top) PNG ones.
find_package(TIFF REQUIRED)
# tinygltf (Debian libtinygltf-dev) reads glTF 2.0; its implementation is compiled into
# src/gltf_reader.cpp (not Debian's shared libtinygltf, which decodes images), with nlohmann json
# (nlohmann-json3-dev).
find_path(METAWALL_TINYGLTF_INCLUDE_DIR tiny_gltf.h REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)

add_library(metawall_mesh STATIC
  src/triangle_mesh.cpp
  src/mesh_io.cpp
  src/gltf_reader.cpp
  src/volume.cpp
  src/dicom_series.cpp
  src/image_stack.cpp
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
  src/partition_merge.cpp
)

target_include_directories(metawall_mesh PUBLIC include)
target_link_libraries(metawall_mesh
  PUBLIC metawall_core glm::glm
  PRIVATE meshoptimizer::meshoptimizer OpenMeshCore OpenMeshTools ZLIB::ZLIB fmt::fmt Threads::Threads
          metawall_gdcm PNG::PNG TIFF::TIFF nlohmann_json::nlohmann_json)
target_include_directories(metawall_mesh SYSTEM PRIVATE ${METAWALL_TINYGLTF_INCLUDE_DIR})
# OpenMesh's headers use M_PI and friends.
target_compile_definitions(metawall_mesh PRIVATE _USE_MATH_DEFINES)

# The hot loops of extraction and of the synthetic fields are written to vectorize; -O3 lets GCC
# do it (RelWithDebInfo is -O2). Debug builds keep their own flags.
if(NOT CMAKE_BUILD_TYPE STREQUAL "Debug")
  set_source_files_properties(src/marching_cubes.cpp src/synthetic.cpp
    PROPERTIES COMPILE_OPTIONS "-O3")
endif()
