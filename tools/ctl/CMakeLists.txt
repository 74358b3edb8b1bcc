# metawall-ctl: asks metawall-stated for its state, a snapshot or its counters (with the wall's
# stream key where stated requires it), writes stream keys, and pairs phones with the web
# handheld (pair: a token from libs/web, the page's URL and its QR code, libqrencode).
find_package(PkgConfig REQUIRED)
pkg_check_modules(QRENCODE REQUIRED IMPORTED_TARGET libqrencode)
add_executable(metawall-ctl main.cpp pair.cpp)
target_link_libraries(metawall-ctl PRIVATE metawall_web metawall_scanout metawall_daemon
  metawall_state_client metawall_auth metawall_wall metawall_core metawall_proto
  PkgConfig::QRENCODE fmt::fmt)
