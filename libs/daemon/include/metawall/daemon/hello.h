// The Hello every stream between the daemons opens with (stream.proto): who is speaking, for
// which wall, in which protocol version, and the newest frame it saw, so that a restarted master
// numbers its frames after it (docs/ARCHITECTURE.md "Frame numbers").
#pragma once

#include <cstdint>

#include "metawall/core/result.h"
#include "metawall/v1/stream.pb.h"

namespace metawall::daemon {

// The stream protocol this build speaks (Hello.version).
inline constexpr uint32_t kStreamProtocolVersion = 1;

// A StreamMessage holding this build's Hello.
v1::StreamMessage helloMessage(v1::Hello::Role role, uint32_t id, uint64_t wall_fingerprint,
                               uint64_t last_frame);

// The checks every receiver makes before it looks at the role: the protocol version, the wall
// fingerprint, and a last_frame of at most `max_last_frame`. The error says which, in words for
// the log.
core::Status checkHello(const v1::Hello& hello, uint64_t wall_fingerprint, uint64_t max_last_frame);

}  // namespace metawall::daemon
