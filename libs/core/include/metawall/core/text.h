// Small text helpers shared by the parsers of files and command-line values (mesh files, NRRD
// headers, key files, address and mode specs). All pure and reentrant; views point into the text
// given.
#pragma once

#include <charconv>
#include <concepts>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace metawall::core {

// The ASCII white space of C's isspace() in the "C" locale.
inline constexpr std::string_view kAsciiSpace = " \t\r\n\f\v";

// `text` without the characters of `chars` at either end.
std::string_view trim(std::string_view text, std::string_view chars = kAsciiSpace);

// The runs of `text` between characters of `separators`; empty runs are skipped, so
// "  a \tb " gives {"a", "b"}.
std::vector<std::string_view> splitWords(std::string_view text,
                                         std::string_view separators = kAsciiSpace);

// Appends the bytes of the hex digits `hex` (upper or lower case; an even count) to `out`.
// Returns the offset in `hex` of the first pair that is not two hex digits, std::string::npos
// when all were; on failure `out` holds the bytes before that pair. For key files.
size_t appendHexBytes(std::string_view hex, std::vector<uint8_t>& out);

// `text` with ASCII letters in lower case (other bytes unchanged), for keywords that files may
// write in any case ("solid", "Type: uchar").
std::string lowerAscii(std::string_view text);

// Whether a number may start with '+' (not followed by a sign). Files written by other programs
// often have one; our own syntaxes (HOST:PORT, modes, ids) do not.
enum class PlusSign { kRefused, kAccepted };

namespace detail {
inline std::string_view withoutPlus(std::string_view text, PlusSign plus) {
  if (plus == PlusSign::kAccepted && text.size() > 1 && text[0] == '+' && text[1] != '-' &&
      text[1] != '+') {
    text.remove_prefix(1);
  }
  return text;
}
}  // namespace detail

// The whole of `text` as a decimal integer of type T: no white space, no trailing characters, in
// T's range ('-' only for signed T). nullopt otherwise.
template <std::integral T>
std::optional<T> parseInt(std::string_view text, PlusSign plus = PlusSign::kRefused) {
  text = detail::withoutPlus(text, plus);
  T value{};
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (text.empty() || ec != std::errc() || ptr != end) return std::nullopt;
  return value;
}

// The whole of `text` as a double (std::from_chars' general format: decimal or scientific, "inf"
// and "nan" too; no hexadecimal). nullopt when anything is left over or the value is out of range.
std::optional<double> parseDouble(std::string_view text, PlusSign plus = PlusSign::kRefused);

// Edit distance between `a` and `b`: the fewest single-character insertions, deletions,
// substitutions and swaps of two adjacent characters that turn one into the other (optimal
// string alignment), so that "colums" and "cloumns" are each one edit from "columns".
size_t editDistance(std::string_view a, std::string_view b);

// The candidate nearest to `word` within `max_distance` edits, for "did you mean" hints on
// mistyped field names and subcommands. Ties go to the earlier candidate; an exact match is
// returned as is. nullopt when none is near enough.
std::optional<std::string_view> closestMatch(std::string_view word,
                                             const std::vector<std::string_view>& candidates,
                                             size_t max_distance = 2);

}  // namespace metawall::core
