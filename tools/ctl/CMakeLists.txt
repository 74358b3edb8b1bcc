# metawall-ctl: asks metawall-stated for its state, a snapshot or its counters (with the wall's
# stream key where stated requires it), and writes stream keys.
add_executable(metawall-ctl main.cpp)
target_link_libraries(metawall-ctl PRIVATE metawall_daemon metawall_state_client metawall_auth
  metawall_wall metawall_core metawall_proto fmt::fmt)
