# libs/state: the pure logic of metawall-stated (docs/ARCHITECTURE.md data flow steps 1 and 3): the handheld
# packet codec (HMAC-SHA256 through OpenSSL), the per-device table with sequence checks, staleness
# and frame-locked packets, the per-source rate limit, snapshot latching, and the blocking client
# of stated's query endpoint that renderers, tools and tests use.
find_package(OpenSSL REQUIRED COMPONENTS Crypto)

add_library(metawall_state STATIC
  src/device_table.cpp
  src/hmac_sha256.cpp
  src/packet_codec.cpp
  src/query_client.cpp
  src/rate_limiter.cpp
  src/snapshot_latch.cpp
  src/state_service.cpp
)
target_include_directories(metawall_state PUBLIC include)
target_link_libraries(metawall_state
  PUBLIC metawall_core metawall_net metawall_proto
  PRIVATE OpenSSL::Crypto fmt::fmt)
