// The JSON that metawall-ctl prints for stated's answers (snapshots, counters), made for scripts
// (jq, Python) rather than for protobuf's JSON reader: field names as the schema spells them
// (snapshot.proto, handheld.proto), every field present, and
//   - 64-bit integers as JSON numbers (protobuf's JSON mapping quotes them as strings), written
//     exactly;
//   - beside every `*_time_us` field (microseconds since the Unix epoch) the same instant as UTC
//     ISO 8601 under the name without `_us`: "latched_time_us": 1766361541123456 and
//     "latched_time": "2025-12-22T00:39:01.123456Z" (null while the time is 0, unset);
//   - enums by name, maps as objects, an unset message field as null, an unset oneof left out.
#pragma once

#include <cstdint>
#include <string>

#include <google/protobuf/message.h>
#include <nlohmann/json.hpp>

namespace metawall::state {

nlohmann::json messageJson(const google::protobuf::Message& message);

// Microseconds since the Unix epoch as UTC ISO 8601 with microseconds:
// "1970-01-01T00:00:00.000001Z".
std::string isoTimeUs(uint64_t us);

}  // namespace metawall::state
