# libs/dataset: the data set metawall-prep writes (DIR/manifest.textproto and its partition
# files) as its readers check it: renderd before it says READY=1, metawall-launch before any
# daemon starts, and `metawall-launch units --check` on a node. No GL, no sockets.
add_library(metawall_dataset STATIC src/dataset.cpp)
target_include_directories(metawall_dataset PUBLIC include)
target_link_libraries(metawall_dataset PUBLIC metawall_core metawall_wall metawall_mesh
  metawall_proto PRIVATE fmt::fmt)
