# libs/auth: the wall's secrets and what proves them. HMAC-SHA256 (the handheld packets' MAC and
# the streams'), the wall's stream key (file, systemd credential, generation) and the handshake
# every daemon stream opens with (docs/SECURITY.md). Links core, proto and OpenSSL's libcrypto;
# no sockets.
find_package(OpenSSL REQUIRED COMPONENTS Crypto)

add_library(metawall_auth STATIC
  src/handshake.cpp
  src/hmac_sha256.cpp
  src/stream_key.cpp
)
target_include_directories(metawall_auth PUBLIC include)
target_link_libraries(metawall_auth
  PUBLIC metawall_core metawall_proto
  PRIVATE OpenSSL::Crypto fmt::fmt)
