# tests of libs/render (and of libs/mesh's culling): real OpenGL through EGL on llvmpipe.
add_executable(metawall_render_tests
  render_fixture.h
  culling_test.cpp
  context_test.cpp
  sort_last_test.cpp
  stencil_test.cpp
  golden_test.cpp
  bad_input_test.cpp
  cluster_lod_render_test.cpp
  colour_test.cpp
  viewers_render_test.cpp
)
target_link_libraries(metawall_render_tests PRIVATE metawall_render metawall_mesh metawall_pixels
  metawall_scanout metawall_prep GTest::gtest_main)
target_include_directories(metawall_render_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
target_compile_definitions(metawall_render_tests PRIVATE
  METAWALL_GOLDEN_DIR="${PROJECT_SOURCE_DIR}/tests/golden"
  METAWALL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The prefix makes `ctest -R '^render\.'` select exactly these tests. Rendering on llvmpipe shares
# 2 cores with everything else: a generous timeout per test.
# Under the sanitizers (make sanitize) LeakSanitizer finds 112 bytes in 2 callocs that Mesa's
# driver leaves behind once it is unloaded, with no frame of ours (and none it could name, the
# module being gone): leaks are not checked here; every other ASan and UBSan check is.
set(render_test_properties TIMEOUT 120)
if(METAWALL_SANITIZE)
  list(APPEND render_test_properties ENVIRONMENT
    "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1")
endif()
gtest_discover_tests(metawall_render_tests TEST_PREFIX "render." PROPERTIES
  ${render_test_properties} DISCOVERY_TIMEOUT 60)
