// The frame prefix shared by the event-loop and the blocking side (framed_stream.h). Internal.
#pragma once

#include <cstdint>

namespace metawall::net {

inline void encodeFrameHeader(uint32_t length, uint8_t* out) {
  out[0] = static_cast<uint8_t>(length);
  out[1] = static_cast<uint8_t>(length >> 8);
  out[2] = static_cast<uint8_t>(length >> 16);
  out[3] = static_cast<uint8_t>(length >> 24);
}

inline uint32_t decodeFrameHeader(const uint8_t* in) {
  return static_cast<uint32_t>(in[0]) | (static_cast<uint32_t>(in[1]) << 8) |
         (static_cast<uint32_t>(in[2]) << 16) | (static_cast<uint32_t>(in[3]) << 24);
}

}  // namespace metawall::net
