#include "metawall/daemon/hello.h"

#include <fmt/format.h>

namespace metawall::daemon {

v1::StreamMessage helloMessage(v1::Hello::Role role, uint32_t id, uint64_t wall_fingerprint,
                               uint64_t last_frame) {
  v1::StreamMessage m;
  v1::Hello* hello = m.mutable_hello();
  hello->set_role(role);
  hello->set_id(id);
  hello->set_wall_fingerprint(wall_fingerprint);
  hello->set_version(kStreamProtocolVersion);
  hello->set_last_frame(last_frame);
  return m;
}

core::Status checkHello(const v1::Hello& hello, uint64_t wall_fingerprint,
                        uint64_t max_last_frame) {
  if (hello.version() != kStreamProtocolVersion) {
    return core::Error(fmt::format("protocol version {}, this build speaks {}", hello.version(),
                                   kStreamProtocolVersion));
  }
  if (hello.wall_fingerprint() != wall_fingerprint) {
    return core::Error(fmt::format("wall fingerprint {:016x} is not this wall's {:016x}",
                                   hello.wall_fingerprint(), wall_fingerprint));
  }
  if (hello.last_frame() > max_last_frame) {
    return core::Error(fmt::format("last frame {} is above the largest frame number {}",
                                   hello.last_frame(), max_last_frame));
  }
  return {};
}

}  // namespace metawall::daemon
