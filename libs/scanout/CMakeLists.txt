# libs/scanout: the sinks a compositor scans its tiles out to after each swap barrier (docs/ARCHITECTURE.md
# data flow step 8): PNG tiles, stitched wall PNGs, a wall thumbnail PNG, H.264 movies (FFmpeg), a
# window (SDL2) and a display through KMS dumb buffers (libdrm, only where found).
find_package(PkgConfig REQUIRED)
# FFmpeg's libraries (libavformat/libavcodec/libswscale): MP4 muxing, H.264 encoding, RGBA → YUV.
pkg_check_modules(METAWALL_FFMPEG REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil
  libswscale)
find_package(SDL2 CONFIG REQUIRED)
option(METAWALL_KMS "Build the KMS scan-out sink where libdrm is found" ON)
if(METAWALL_KMS)
  pkg_check_modules(METAWALL_LIBDRM IMPORTED_TARGET libdrm)
endif()

add_library(metawall_scanout STATIC
  src/sink.cpp
  src/png_io.cpp
  src/wall_canvas.cpp
  src/wall_stitcher.cpp
  src/png_tile_sink.cpp
  src/stitched_wall_sink.cpp
  src/image_scale.cpp
  src/thumbnail_sink.cpp
  src/movie_writer.cpp
  src/movie_sink.cpp
  src/window_sink.cpp
  src/kms_spec.cpp
  src/sink_group.cpp
  src/make_sink.cpp
)
target_include_directories(metawall_scanout PUBLIC include)
target_link_libraries(metawall_scanout
  PUBLIC metawall_core metawall_pixels metawall_wall
  PRIVATE fmt::fmt PNG::PNG PkgConfig::METAWALL_FFMPEG SDL2::SDL2)
if(TARGET PkgConfig::METAWALL_LIBDRM)
  target_sources(metawall_scanout PRIVATE src/kms_sink.cpp)
  target_link_libraries(metawall_scanout PRIVATE PkgConfig::METAWALL_LIBDRM)
  # PUBLIC: kms_sink.h declares KmsSink only under this definition.
  target_compile_definitions(metawall_scanout PUBLIC METAWALL_HAVE_KMS)
else()
  message(STATUS "metawall_scanout: libdrm not found, building without the KMS sink")
endif()
