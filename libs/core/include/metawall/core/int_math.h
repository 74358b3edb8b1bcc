// Integer division that rounds towards -inf or +inf. C++ division truncates towards 0, which is
// wrong for pixel coordinates left of or above an origin: the pixel of wall x = -1 in a viewport
// of scale 2 at x = 0 is -1, not 0. And a time moved by a signed offset without wrapping.
#pragma once

#include <concepts>
#include <cstdint>
#include <limits>
#include <type_traits>

namespace metawall::core {

// floor(a / b) and ceil(a / b) for any signs, in the type of `a` (b converts to it). Preconditions:
// b != 0, and not a = min, b = -1 (the quotient would overflow, as it does for a / b). Pure.
template <std::signed_integral T>
constexpr T floorDiv(T a, std::type_identity_t<T> b) {
  const T q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

template <std::signed_integral T>
constexpr T ceilDiv(T a, std::type_identity_t<T> b) {
  const T q = a / b;
  return (a % b != 0 && ((a < 0) == (b < 0))) ? q + 1 : q;
}

// t + offset, clamped to [0, UINT64_MAX]: a time (µs) moved by an offset, both possibly network
// input, never wraps. Any int64 offset, INT64_MIN included. Pure.
constexpr uint64_t addSaturating(uint64_t t, int64_t offset) {
  if (offset >= 0) {
    const auto up = static_cast<uint64_t>(offset);
    return t > std::numeric_limits<uint64_t>::max() - up ? std::numeric_limits<uint64_t>::max()
                                                         : t + up;
  }
  // -(offset + 1) fits for every negative offset; the magnitude is one more.
  const uint64_t down = static_cast<uint64_t>(-(offset + 1)) + 1;
  return t < down ? 0 : t - down;
}

}  // namespace metawall::core
