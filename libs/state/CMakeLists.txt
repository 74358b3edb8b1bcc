# libs/state: the pure logic of metawall-stated (docs/ARCHITECTURE.md data flow steps 1 and 3): the
# handheld packet codec (HMAC-SHA256 through OpenSSL), the per-device table with sequence checks,
# staleness and frame-locked packets, the per-source rate limit and snapshot latching. Links core
# and proto; no sockets.
find_package(OpenSSL REQUIRED COMPONENTS Crypto)

add_library(metawall_state STATIC
  src/device_table.cpp
  src/hmac_sha256.cpp
  src/packet_codec.cpp
  src/rate_limiter.cpp
  src/snapshot_latch.cpp
  src/state_service.cpp
)
target_include_directories(metawall_state PUBLIC include)
target_link_libraries(metawall_state
  PUBLIC metawall_core metawall_proto
  PRIVATE OpenSSL::Crypto fmt::fmt)

# metawall_state_client: the blocking client of stated's query endpoint (query_client.h) that
# renderers, tools and tests use. Its own target because it is the one part that needs sockets:
# it links net, which the state logic does not.
add_library(metawall_state_client STATIC src/query_client.cpp)
target_include_directories(metawall_state_client PUBLIC include)
target_link_libraries(metawall_state_client
  PUBLIC metawall_core metawall_net metawall_proto
  PRIVATE fmt::fmt)
