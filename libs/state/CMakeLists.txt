# libs/state: the pure logic of metawall-stated (docs/ARCHITECTURE.md data flow steps 1 and 3): the
# handheld packet codec (HMAC-SHA256 from libs/auth), the per-device table with sequence checks,
# staleness and frame-locked packets, the per-source rate limit, snapshot latching and the query
# streams' gate (query_gate.h: the handshake from libs/auth), the gaze prediction (libs/wall
# gaze_motion.h, per device) and each device's clock offset (clock_offset.h). Links core, auth,
# proto and wall; no sockets.
add_library(metawall_state STATIC
  src/clock_offset.cpp
  src/device_table.cpp
  src/packet_codec.cpp
  src/query_gate.cpp
  src/rate_limiter.cpp
  src/snapshot_latch.cpp
  src/state_service.cpp
)
target_include_directories(metawall_state PUBLIC include)
target_link_libraries(metawall_state
  PUBLIC metawall_core metawall_auth metawall_proto metawall_wall
  PRIVATE fmt::fmt)

# metawall_state_client: the blocking client of stated's query endpoint (query_client.h) that
# renderers, tools and tests use, and the JSON metawall-ctl prints of its answers
# (message_json.h). Its own target because it is the one part that needs sockets: it links net,
# which the state logic does not. It links auth for the query stream's handshake.
find_package(nlohmann_json 3 REQUIRED)
add_library(metawall_state_client STATIC src/query_client.cpp src/message_json.cpp)
target_include_directories(metawall_state_client PUBLIC include)
target_link_libraries(metawall_state_client
  PUBLIC metawall_core metawall_auth metawall_net metawall_proto nlohmann_json::nlohmann_json
  PRIVATE fmt::fmt)
