#include "metawall/state/message_json.h"

#include <cstdlib>
#include <ctime>
#include <string_view>

#include <fmt/format.h>
#include <google/protobuf/descriptor.h>

namespace metawall::state {
namespace {

using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

constexpr std::string_view kTimeSuffix = "_time_us";

// One value of `field`: element `index` of a repeated field, or the field itself (index < 0).
nlohmann::json value(const Message& m, const FieldDescriptor* f, int index) {
  const Reflection* r = m.GetReflection();
  const bool rep = index >= 0;
  switch (f->cpp_type()) {
    case FieldDescriptor::CPPTYPE_INT32:
      return rep ? r->GetRepeatedInt32(m, f, index) : r->GetInt32(m, f);
    case FieldDescriptor::CPPTYPE_INT64:
      return rep ? r->GetRepeatedInt64(m, f, index) : r->GetInt64(m, f);
    case FieldDescriptor::CPPTYPE_UINT32:
      return rep ? r->GetRepeatedUInt32(m, f, index) : r->GetUInt32(m, f);
    case FieldDescriptor::CPPTYPE_UINT64:
      return rep ? r->GetRepeatedUInt64(m, f, index) : r->GetUInt64(m, f);
    case FieldDescriptor::CPPTYPE_DOUBLE:
      return rep ? r->GetRepeatedDouble(m, f, index) : r->GetDouble(m, f);
    case FieldDescriptor::CPPTYPE_FLOAT: {
      // The shortest decimal that reads back as the same float (0.1, not 0.10000000149011612).
      const float x = rep ? r->GetRepeatedFloat(m, f, index) : r->GetFloat(m, f);
      return std::strtod(fmt::format("{}", x).c_str(), nullptr);
    }
    case FieldDescriptor::CPPTYPE_BOOL:
      return rep ? r->GetRepeatedBool(m, f, index) : r->GetBool(m, f);
    case FieldDescriptor::CPPTYPE_ENUM: {
      const auto* e = rep ? r->GetRepeatedEnum(m, f, index) : r->GetEnum(m, f);
      return e->name();
    }
    case FieldDescriptor::CPPTYPE_STRING: {
      std::string s = rep ? r->GetRepeatedString(m, f, index) : r->GetString(m, f);
      // Bytes (a packet's MAC) as hex: not text, and hex is how keys and MACs are written.
      if (f->type() == FieldDescriptor::TYPE_BYTES) {
        std::string hex;
        for (unsigned char c : s) hex += fmt::format("{:02x}", c);
        return hex;
      }
      return s;
    }
    case FieldDescriptor::CPPTYPE_MESSAGE:
      return messageJson(rep ? r->GetRepeatedMessage(m, f, index) : r->GetMessage(m, f));
  }
  return nullptr;
}

}  // namespace

std::string isoTimeUs(uint64_t us) {
  const auto seconds = static_cast<std::time_t>(us / 1'000'000);
  std::tm utc{};
  gmtime_r(&seconds, &utc);
  return fmt::format("{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:06}Z", utc.tm_year + 1900,
                     utc.tm_mon + 1, utc.tm_mday, utc.tm_hour, utc.tm_min, utc.tm_sec,
                     us % 1'000'000);
}

nlohmann::json messageJson(const Message& m) {
  nlohmann::json j = nlohmann::json::object();
  const Reflection* r = m.GetReflection();
  const auto* d = m.GetDescriptor();
  for (int i = 0; i < d->field_count(); ++i) {
    const FieldDescriptor* f = d->field(i);
    if (f->real_containing_oneof() != nullptr && !r->HasField(m, f)) continue;
    nlohmann::json v;
    if (f->is_map()) {
      v = nlohmann::json::object();
      const auto* key = f->message_type()->map_key();
      const auto* val = f->message_type()->map_value();
      for (int k = 0; k < r->FieldSize(m, f); ++k) {
        const Message& entry = r->GetRepeatedMessage(m, f, k);
        const nlohmann::json kj = value(entry, key, -1);
        v[kj.is_string() ? kj.get<std::string>() : kj.dump()] = value(entry, val, -1);
      }
    } else if (f->is_repeated()) {
      v = nlohmann::json::array();
      for (int k = 0; k < r->FieldSize(m, f); ++k) v.push_back(value(m, f, k));
    } else if (f->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE && !r->HasField(m, f)) {
      v = nullptr;
    } else {
      v = value(m, f, -1);
    }
    const std::string& name = f->name();
    j[name] = v;
    if (name.ends_with(kTimeSuffix) && f->cpp_type() == FieldDescriptor::CPPTYPE_UINT64 &&
        !f->is_repeated()) {
      const uint64_t us = v.get<uint64_t>();
      j[name.substr(0, name.size() - 3)] =
          us == 0 ? nlohmann::json(nullptr) : nlohmann::json(isoTimeUs(us));
    }
  }
  return j;
}

}  // namespace metawall::state
