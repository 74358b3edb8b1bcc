# libs/wall: wall geometry, visual acuity, the foveated pyramid, off-axis frusta and the renderer
# planner. Pure and deterministic (no I/O, no protobuf): every daemon computes the same plan.
add_library(metawall_wall STATIC
  src/geometry.cpp
  src/acuity.cpp
  src/pyramid.cpp
  src/frustum.cpp
  src/planner.cpp
)
target_include_directories(metawall_wall PUBLIC include)
# GLM is header-only and lives in the system include path (libglm-dev).
target_link_libraries(metawall_wall PUBLIC metawall_core)
