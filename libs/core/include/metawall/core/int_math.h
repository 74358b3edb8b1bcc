// Integer division that rounds towards -inf or +inf. C++ division truncates towards 0, which is
// wrong for pixel coordinates left of or above an origin: the pixel of wall x = -1 in a viewport
// of scale 2 at x = 0 is -1, not 0.
#pragma once

#include <concepts>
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

}  // namespace metawall::core
