# libs/pixels: the compositing path, pure (no I/O): pixel buffers, the fragment codec a renderer
# uses to route its viewport to the compositors (docs/ARCHITECTURE.md step 6) and the z-composite
# with pixel replication the compositors run (step 7), with scalar, SSE4.1 and AVX2 kernels picked
# at run time, and the overlay of gaze and viewports drawn over a composited tile. Frame pacing is
# libs/pacing's.
add_library(metawall_pixels STATIC
  src/image.cpp
  src/fragment_codec.cpp
  src/composite.cpp
  src/composite_kernels_x86.cpp
  src/compositor.cpp
  src/image_compare.cpp
  src/overlay.cpp
)
target_include_directories(metawall_pixels PUBLIC include)
target_link_libraries(metawall_pixels PUBLIC metawall_core metawall_wall metawall_proto
  PUBLIC Threads::Threads PRIVATE fmt::fmt)
# The compositing loops are the compositor's hot path; -O3 lets GCC unroll and vectorize the
# scalar parts (RelWithDebInfo is -O2). Debug builds keep their own flags.
if(NOT CMAKE_BUILD_TYPE STREQUAL "Debug")
  set_source_files_properties(src/composite.cpp src/composite_kernels_x86.cpp
    PROPERTIES COMPILE_OPTIONS "-O3")
endif()
