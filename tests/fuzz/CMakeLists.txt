# Fuzz targets: each <name>_fuzz.cpp defines LLVMFuzzerTestOneInput, with a seed corpus in
# corpus/<name>/. Under g++ (make test) each is linked with replay_main.cpp and run over its corpus
# and thousands of deterministic mutations as a ctest. With METAWALL_FUZZ=ON and clang
# (make fuzz) each becomes a real libFuzzer binary, coverage-guided, with ASan and UBSan.

function(metawall_fuzz_target name)
  if(METAWALL_FUZZ)
    add_executable(${name}_fuzz ${name}_fuzz.cpp)
    target_link_libraries(${name}_fuzz PRIVATE ${ARGN})
    target_link_options(${name}_fuzz PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${name}_replay ${name}_fuzz.cpp replay_main.cpp)
    target_link_libraries(${name}_replay PRIVATE ${ARGN})
    add_test(NAME fuzz.${name}
             COMMAND ${name}_replay ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name} 3000)
    set_tests_properties(fuzz.${name} PROPERTIES TIMEOUT 300 LABELS fuzz)
    add_dependencies(metawall_unit_tests ${name}_replay)  # make sanitize runs them too
  endif()
endfunction()

metawall_fuzz_target(wall_file metawall_wall)
metawall_fuzz_target(partition_file metawall_mesh)
metawall_fuzz_target(mesh_file metawall_mesh)
metawall_fuzz_target(gltf metawall_mesh)
metawall_fuzz_target(volume_slices metawall_mesh)
metawall_fuzz_target(stream_handshake metawall_auth)
if(TARGET metawall_pixels)
  metawall_fuzz_target(fragment metawall_pixels)
endif()
if(TARGET metawall_state)
  metawall_fuzz_target(handheld_packet metawall_state)
endif()
if(TARGET metawall_usb)
  metawall_fuzz_target(usb_report metawall_usb)
endif()
if(TARGET metawall_trackers)
  # metawall-bridge's decoders of what trackers send (tools/bridge).
  metawall_fuzz_target(pupil_surface metawall_trackers)
  metawall_fuzz_target(opentrack_datagram metawall_trackers)
endif()
if(TARGET metawall_web)
  # metawall-webd's decoder of the page's WebSocket messages (daemons/webd).
  metawall_fuzz_target(web_message metawall_web)
endif()
