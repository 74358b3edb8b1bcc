# metawall-webd: the web handheld (docs/ARCHITECTURE.md "Web handheld"): one page over HTTP and
# a WebSocket (libwebsockets, its own service loop on a thread of its own: Debian's build has no
# libevent integration), each paired phone a device whose packets webd signs and sends to stated
# over UDP. The logic is libs/web's; the page (page/) is embedded at build time.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LWS REQUIRED IMPORTED_TARGET libwebsockets)
find_package(CLI11 CONFIG REQUIRED)

set(METAWALL_PAGE_FILES ${CMAKE_CURRENT_SOURCE_DIR}/page/index.html
    ${CMAKE_CURRENT_SOURCE_DIR}/page/app.js ${CMAKE_CURRENT_SOURCE_DIR}/page/style.css)
set(METAWALL_PAGE_CPP ${CMAKE_CURRENT_BINARY_DIR}/page_assets.cpp)
add_custom_command(
  OUTPUT ${METAWALL_PAGE_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${METAWALL_PAGE_CPP}
          -DPAGE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/page -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_page.cmake
  DEPENDS ${METAWALL_PAGE_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/embed_page.cmake
  COMMENT "Embedding daemons/webd/page/"
  VERBATIM)

add_executable(metawall-webd main.cpp src/web_server.cpp src/stated_poller.cpp
  ${METAWALL_PAGE_CPP})
target_include_directories(metawall-webd PRIVATE src)
target_link_libraries(metawall-webd PRIVATE metawall_web metawall_handheld metawall_state
  metawall_state_client metawall_daemon metawall_net metawall_wall metawall_auth metawall_core
  metawall_proto PkgConfig::LWS CLI11::CLI11 fmt::fmt Threads::Threads)
