# Every schema of the stack, compiled once into one static library.
file(GLOB METAWALL_PROTOS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/metawall/v1/*.proto)
add_library(metawall_proto STATIC ${METAWALL_PROTOS})
protobuf_generate(TARGET metawall_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
# Generated code is not ours to warn about: SYSTEM keeps its warnings out of -Werror.
target_include_directories(metawall_proto SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(metawall_proto PUBLIC protobuf::libprotobuf)
target_compile_options(metawall_proto PRIVATE -w)
set_target_properties(metawall_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
