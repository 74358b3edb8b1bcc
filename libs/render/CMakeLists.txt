# libs/render: headless OpenGL rendering of one renderer's partition (docs/ARCHITECTURE.md step 5): EGL
# context (surfaceless Mesa / llvmpipe, or a GPU's EGL device), cluster culling, stencil masks and
# screen-door seams, readback into pixels::ViewportImage. Shaders live in shaders/ and are
# embedded at build time into a generated source of string constants.
find_package(OpenGL REQUIRED COMPONENTS OpenGL EGL)

file(GLOB METAWALL_SHADER_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/shaders/*.glsl)
set(METAWALL_SHADERS_CPP ${CMAKE_CURRENT_BINARY_DIR}/embedded_shaders.cpp)
add_custom_command(
  OUTPUT ${METAWALL_SHADERS_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${METAWALL_SHADERS_CPP} "-DSHADERS=${METAWALL_SHADER_FILES}"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_shaders.cmake
  DEPENDS ${METAWALL_SHADER_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/embed_shaders.cmake
  COMMENT "Embedding shaders/*.glsl"
  VERBATIM)

add_library(metawall_render STATIC
  src/gl_context.cpp
  src/gl_util.cpp
  src/partition_renderer.cpp
  ${METAWALL_SHADERS_CPP}
)
target_include_directories(metawall_render PUBLIC include PRIVATE src)
target_link_libraries(metawall_render
  PUBLIC metawall_core metawall_mesh metawall_pixels metawall_wall
  PRIVATE OpenGL::OpenGL OpenGL::EGL fmt::fmt)
