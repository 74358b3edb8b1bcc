# libs/web: the logic of metawall-webd (docs/ARCHITECTURE.md "Web handheld"), pure so that it is
# tested without a browser or a socket: pairing tokens signed with the wall's stream key, the
# page's WebSocket messages decoded and checked (nlohmann-json), one paired phone's session (its
# HandheldState, its packets' sequence, its rate limit) and the JSON webd sends the page.
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
add_library(metawall_web STATIC
  src/base64url.cpp
  src/pairing.cpp
  src/phone_message.cpp
  src/phone_session.cpp
  src/page_json.cpp
)
target_include_directories(metawall_web PUBLIC include)
target_link_libraries(metawall_web
  PUBLIC metawall_handheld metawall_state metawall_wall metawall_auth metawall_core metawall_proto
         nlohmann_json::nlohmann_json
  PRIVATE OpenSSL::Crypto fmt::fmt)
