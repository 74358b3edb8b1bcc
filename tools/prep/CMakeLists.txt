# metawall-prep: the pipeline as a library (tests call it directly) and the program around it.
add_library(metawall_prep STATIC
  pipeline.cpp plan_table.cpp progress.cpp interrupt.cpp system_memory.cpp)
target_include_directories(metawall_prep PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(metawall_prep PUBLIC metawall_core metawall_wall metawall_mesh
  PRIVATE metawall_dataset Threads::Threads)

add_executable(metawall-prep main.cpp)
target_link_libraries(metawall-prep PRIVATE metawall_prep metawall_daemon)
