// Protobuf wire-format writing for the few messages stated builds by hand on its hot paths
// (SignedPacket, Snapshot, QueryResponse), byte for byte what protobuf's serializer writes: fields
// in number order, proto3 defaults left out. Unit tests compare against protobuf's own output.
#pragma once

#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <string_view>

namespace metawall::state::wire {

constexpr uint32_t kVarint = 0;
constexpr uint32_t kLengthDelimited = 2;

inline void appendVarint(std::string& out, uint64_t value) {
  while (value >= 0x80) {
    out.push_back(static_cast<char>((value & 0x7f) | 0x80));
    value >>= 7;
  }
  out.push_back(static_cast<char>(value));
}

inline size_t varintSize(uint64_t value) {
  size_t n = 1;
  while (value >= 0x80) {
    value >>= 7;
    ++n;
  }
  return n;
}

inline void appendTag(std::string& out, uint32_t field, uint32_t wire_type) {
  appendVarint(out, (static_cast<uint64_t>(field) << 3) | wire_type);
}

// A bytes / string / message field, left out when empty unless `always` (a set sub-message).
inline void appendBytesField(std::string& out, uint32_t field, std::string_view bytes,
                             bool always = false) {
  if (bytes.empty() && !always) return;
  appendTag(out, field, kLengthDelimited);
  appendVarint(out, bytes.size());
  out.append(bytes);
}

// A sint64 field's varint (zigzag: 0, -1, 1, -2, ... as 0, 1, 2, 3, ...), without signed
// overflow for any value.
inline uint64_t zigzag(int64_t value) {
  return (static_cast<uint64_t>(value) << 1) ^ static_cast<uint64_t>(value >> 63);
}

// Encoded sizes, so that a large message can be written into a buffer sized once.
inline size_t tagSize(uint32_t field) {
  return varintSize(static_cast<uint64_t>(field) << 3);
}
inline size_t varintFieldSize(uint32_t field, uint64_t value) {
  return value == 0 ? 0 : tagSize(field) + varintSize(value);
}
inline size_t bytesFieldSize(uint32_t field, size_t n, bool always = false) {
  return n == 0 && !always ? 0 : tagSize(field) + varintSize(n) + n;
}

// Writes into memory sized beforehand with the *Size functions above (no capacity checks, no
// reallocation): what the snapshot path uses for its 1,000-device messages.
class RawWriter {
 public:
  explicit RawWriter(char* at) : p_(at) {}
  char* position() const { return p_; }
  void varint(uint64_t value) {
    while (value >= 0x80) {
      *p_++ = static_cast<char>((value & 0x7f) | 0x80);
      value >>= 7;
    }
    *p_++ = static_cast<char>(value);
  }
  void tag(uint32_t field, uint32_t wire_type) {
    varint((static_cast<uint64_t>(field) << 3) | wire_type);
  }
  void varintField(uint32_t field, uint64_t value) {
    if (value == 0) return;
    tag(field, kVarint);
    varint(value);
  }
  // The tag and length of a length-delimited field whose `n` bytes the caller writes next.
  void lengthPrefix(uint32_t field, size_t n) {
    tag(field, kLengthDelimited);
    varint(n);
  }
  void bytesField(uint32_t field, std::string_view bytes, bool always = false) {
    if (bytes.empty() && !always) return;
    lengthPrefix(field, bytes.size());
    raw(bytes);
  }
  void raw(std::string_view bytes) {
    // An empty view may have no data at all, which memcpy must not be given even for 0 bytes.
    if (bytes.empty()) return;
    std::memcpy(p_, bytes.data(), bytes.size());
    p_ += bytes.size();
  }

 private:
  char* p_;
};

}  // namespace metawall::state::wire
