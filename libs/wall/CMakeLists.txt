# libs/wall: the wall file (loading, validation and warnings, protobuf text format), wall
# geometry, visual acuity, the foveated pyramid, off-axis frusta and the renderer planner. Pure
# and deterministic (no I/O but reading the wall file): every daemon computes the same plan.
# gaze_motion and gaze_trace: eye movements classified and the gaze predicted from a device's
# samples, and synthetic eye-tracker traces to test and measure that with.
# roles: which device drives the gaze, the orientation and the head; head_frame: a head
# tracker's frame tied to the wall's; viewers: several viewers' pyramids and the renderers split
# between them.
# from_wall_file turns a validated wall file into these types. Links core and proto (the wall file's schema).
add_library(metawall_wall STATIC
  src/wall_file.cpp
  src/wall_warnings.cpp
  src/geometry.cpp
  src/acuity.cpp
  src/pyramid.cpp
  src/frustum.cpp
  src/planner.cpp
  src/from_wall_file.cpp
  src/hypervolume.cpp
  src/frame_view.cpp
  src/lod_governor.cpp
  src/lod_tau.cpp
  src/gaze_motion.cpp
  src/gaze_trace.cpp
  src/roles.cpp
  src/head_frame.cpp
  src/viewers.cpp
)
target_include_directories(metawall_wall PUBLIC include)
find_package(glm CONFIG REQUIRED)
target_link_libraries(metawall_wall PUBLIC metawall_core metawall_proto glm::glm PRIVATE fmt::fmt)
