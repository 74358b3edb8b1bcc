# The GPU check kit (tests/gpu/README.md): bundle.sh copies what check.sh runs on a GPU machine.
# metawall_egl_devices lists the EGL devices (check.sh's first step); the kit's test runs
# check.sh --local in quick mode on this machine's Mesa and checks its JSON.
find_package(OpenGL REQUIRED COMPONENTS EGL)
add_executable(metawall_egl_devices ${CMAKE_CURRENT_SOURCE_DIR}/egl_devices.cpp)
target_link_libraries(metawall_egl_devices PRIVATE OpenGL::EGL)
# The render bench is EXCLUDE_FROM_ALL (make bench); the kit's test runs it, so the default
# build makes it too.
add_custom_target(metawall_gpu_kit ALL DEPENDS metawall_egl_devices metawall_render_bench)
add_test(NAME gpu_kit.CheckLocalQuick
  COMMAND ${CMAKE_COMMAND} -E env METAWALL_GPU_CHECK_QUICK=1
    ${CMAKE_CURRENT_SOURCE_DIR}/test_check_local.sh ${CMAKE_BINARY_DIR}
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(gpu_kit.CheckLocalQuick PROPERTIES TIMEOUT 240 LABELS "gpu-kit;normal")
