#include "metawall/usb/hid_descriptor.h"

#include <fmt/format.h>

#include <algorithm>
#include <map>
#include <optional>

namespace metawall::usb {
namespace {

// Item tags (HID 1.11 sections 6.2.2.4-6.2.2.8), by type.
constexpr int kTypeMain = 0, kTypeGlobal = 1, kTypeLocal = 2;
constexpr int kMainInput = 0x8;
constexpr int kGlobalUsagePage = 0x0, kGlobalLogicalMin = 0x1, kGlobalLogicalMax = 0x2,
              kGlobalReportSize = 0x7, kGlobalReportId = 0x8, kGlobalReportCount = 0x9,
              kGlobalPush = 0xA, kGlobalPop = 0xB;
constexpr int kLocalUsage = 0x0, kLocalUsageMin = 0x1, kLocalUsageMax = 0x2;

constexpr uint32_t kPageGenericDesktop = 0x01, kPageButton = 0x09, kPageDigitizer = 0x0D;
constexpr uint32_t kUsageX = 0x30, kUsageY = 0x31;
constexpr uint32_t kUsageTipSwitch = 0x42, kUsageBarrelSwitch = 0x44;

// Input item data bits (section 6.2.2.5).
constexpr uint32_t kInputConstant = 1u << 0, kInputVariable = 1u << 1, kInputRelative = 1u << 2;

// A report cannot exceed what one interrupt transfer of a high-speed endpoint carries many times
// over; anything larger is a broken descriptor, not a device.
constexpr uint64_t kMaxReportBits = 8 * 4096;
constexpr int kMaxPushDepth = 16;

struct Globals {
  uint32_t usage_page = 0;
  int64_t logical_min = 0, logical_max = 0;
  // Raw bytes of Logical Maximum, to re-read it unsigned when the minimum is not negative.
  uint32_t logical_max_raw = 0;
  int logical_max_size = 0;
  uint32_t report_size = 0, report_count = 0;
  uint8_t report_id = 0;
};

struct Locals {
  std::vector<uint32_t> usages;  // extended usages: page << 16 | id
  std::optional<uint32_t> usage_min, usage_max;
  void clear() { *this = Locals{}; }
};

struct ReportFields {
  uint64_t bits = 0;
  std::optional<HidField> x, y;
  std::vector<HidButton> buttons;
  std::vector<HidButton> digitizer_buttons;
};

int64_t signExtend(uint32_t raw, int size_bytes) {
  switch (size_bytes) {
    case 1:
      return static_cast<int8_t>(raw);
    case 2:
      return static_cast<int16_t>(raw);
    case 4:
      return static_cast<int32_t>(raw);
    default:
      return 0;
  }
}

uint32_t extended(uint32_t value, int size_bytes, uint32_t page) {
  // A 4-byte usage carries its page in the high 16 bits (section 6.2.2.8).
  return size_bytes == 4 ? value : (page << 16) | (value & 0xFFFF);
}

}  // namespace

core::Result<AbsolutePointerLayout> parseAbsolutePointerLayout(
    std::span<const uint8_t> descriptor) {
  Globals globals;
  std::vector<Globals> stack;
  Locals locals;
  bool uses_report_ids = false;
  std::map<uint8_t, ReportFields> reports;
  std::vector<uint8_t> order;  // report ids in the order they first appear
  auto at = [](size_t offset) { return fmt::format("report descriptor byte {}", offset); };

  size_t pos = 0;
  while (pos < descriptor.size()) {
    const size_t item_at = pos;
    const uint8_t prefix = descriptor[pos++];
    if (prefix == 0xFE) {  // long item: bDataSize, bLongItemTag, data
      if (pos + 2 > descriptor.size()) return core::Error(at(item_at) + ": long item truncated");
      pos += 2 + descriptor[pos];
      if (pos > descriptor.size()) return core::Error(at(item_at) + ": long item truncated");
      continue;
    }
    const int size = (prefix & 3) == 3 ? 4 : (prefix & 3);
    const int type = (prefix >> 2) & 3;
    const int tag = prefix >> 4;
    if (pos + size > descriptor.size()) return core::Error(at(item_at) + ": item truncated");
    uint32_t value = 0;
    for (int i = 0; i < size; ++i) value |= uint32_t{descriptor[pos + i]} << (8 * i);
    pos += size;

    if (type == kTypeGlobal) {
      switch (tag) {
        case kGlobalUsagePage:
          globals.usage_page = value & 0xFFFF;
          break;
        case kGlobalLogicalMin:
          globals.logical_min = signExtend(value, size);
          break;
        case kGlobalLogicalMax:
          globals.logical_max = signExtend(value, size);
          globals.logical_max_raw = value;
          globals.logical_max_size = size;
          break;
        case kGlobalReportSize:
          globals.report_size = value;
          break;
        case kGlobalReportCount:
          globals.report_count = value;
          break;
        case kGlobalReportId:
          if (value == 0 || value > 255) {
            return core::Error(at(item_at) + fmt::format(": report id {} is not in 1..255", value));
          }
          globals.report_id = static_cast<uint8_t>(value);
          uses_report_ids = true;
          break;
        case kGlobalPush:
          if (stack.size() >= kMaxPushDepth) return core::Error(at(item_at) + ": Push too deep");
          stack.push_back(globals);
          break;
        case kGlobalPop:
          if (stack.empty()) return core::Error(at(item_at) + ": Pop without Push");
          globals = stack.back();
          stack.pop_back();
          break;
        default:
          break;  // physical range, units: not needed for a normalized position
      }
      continue;
    }
    if (type == kTypeLocal) {
      switch (tag) {
        case kLocalUsage:
          locals.usages.push_back(extended(value, size, globals.usage_page));
          break;
        case kLocalUsageMin:
          locals.usage_min = extended(value, size, globals.usage_page);
          break;
        case kLocalUsageMax:
          locals.usage_max = extended(value, size, globals.usage_page);
          break;
        default:
          break;  // designators, strings, delimiters
      }
      continue;
    }
    if (type != kTypeMain) continue;  // reserved type: skip its data

    if (tag == kMainInput) {
      if (globals.report_size > 32) {
        return core::Error(at(item_at) + fmt::format(": report size {} is more than 32 bits",
                                                     globals.report_size));
      }
      ReportFields& report = reports[globals.report_id];
      if (std::find(order.begin(), order.end(), globals.report_id) == order.end()) {
        order.push_back(globals.report_id);
      }
      const uint64_t total = uint64_t{globals.report_size} * globals.report_count;
      if (report.bits + total > kMaxReportBits) {
        return core::Error(at(item_at) + ": report longer than 4096 bytes");
      }
      const bool variable = (value & kInputVariable) && !(value & kInputConstant);
      if (variable && globals.report_size > 0) {
        int64_t min = globals.logical_min;
        int64_t max = globals.logical_max;
        // Logical Maximum is signed by the spec, but devices with a non-negative minimum write
        // e.g. 0xFFFF in two bytes meaning 65535; read it unsigned then (as Linux hid-core does).
        if (min >= 0 && max < min) max = globals.logical_max_raw;
        for (uint32_t i = 0; i < globals.report_count; ++i) {
          std::optional<uint32_t> usage;
          if (!locals.usages.empty()) {
            usage = locals.usages[std::min<size_t>(i, locals.usages.size() - 1)];
          } else if (locals.usage_min) {
            const uint64_t u = uint64_t{*locals.usage_min} + i;
            usage = static_cast<uint32_t>(
                locals.usage_max ? std::min<uint64_t>(u, *locals.usage_max) : u);
          }
          const uint32_t offset =
              static_cast<uint32_t>(report.bits + uint64_t{i} * globals.report_size);
          if (!usage) continue;
          const uint32_t page = *usage >> 16, id = *usage & 0xFFFF;
          HidField field{offset, globals.report_size, 0, 0, min < 0};
          const bool fits = min >= INT32_MIN && max <= INT32_MAX;
          if (page == kPageGenericDesktop && (id == kUsageX || id == kUsageY) &&
              !(value & kInputRelative) && fits && max > min) {
            field.logical_min = static_cast<int32_t>(min);
            field.logical_max = static_cast<int32_t>(max);
            std::optional<HidField>& slot = id == kUsageX ? report.x : report.y;
            if (!slot) slot = field;  // the first contact of a multi-touch digitizer
          } else if (page == kPageButton && id >= 1 && id <= 32 && globals.report_size == 1) {
            report.buttons.push_back({offset, id - 1});
          } else if (page == kPageDigitizer && globals.report_size == 1 &&
                     (id == kUsageTipSwitch || id == kUsageBarrelSwitch)) {
            const uint32_t button = id == kUsageTipSwitch ? 0 : 1;
            const bool taken =
                std::any_of(report.digitizer_buttons.begin(), report.digitizer_buttons.end(),
                            [&](const HidButton& b) { return b.button == button; });
            if (!taken) report.digitizer_buttons.push_back({offset, button});
          }
        }
      }
      report.bits += total;
      locals.clear();
      continue;
    }
    // Output, Feature, Collection, End Collection: local items end with every main item.
    locals.clear();
  }

  for (uint8_t id : order) {
    ReportFields& report = reports[id];
    if (!report.x || !report.y) continue;
    AbsolutePointerLayout layout;
    layout.uses_report_ids = uses_report_ids;
    layout.report_id = uses_report_ids ? id : 0;
    layout.report_bytes = static_cast<size_t>((report.bits + 7) / 8) + (uses_report_ids ? 1 : 0);
    layout.x = *report.x;
    layout.y = *report.y;
    layout.buttons = report.buttons;
    for (const HidButton& b : report.digitizer_buttons) {
      const bool taken = std::any_of(layout.buttons.begin(), layout.buttons.end(),
                                     [&](const HidButton& o) { return o.button == b.button; });
      if (!taken) layout.buttons.push_back(b);
    }
    return layout;
  }
  return core::Error(
      "report descriptor: no input report with absolute X and Y (Generic Desktop "
      "usages 0x30/0x31)");
}

int64_t extractField(std::span<const uint8_t> data, const HidField& field) {
  uint64_t raw = 0;
  for (uint32_t i = 0; i < field.bit_size; ++i) {
    const uint32_t bit = field.bit_offset + i;
    if ((data[bit / 8] >> (bit % 8)) & 1) raw |= uint64_t{1} << i;
  }
  if (field.is_signed && field.bit_size < 64 && (raw >> (field.bit_size - 1)) & 1) {
    return static_cast<int64_t>(raw) - (int64_t{1} << field.bit_size);
  }
  return static_cast<int64_t>(raw);
}

ReportOutcome decodeAbsoluteReport(const AbsolutePointerLayout& layout,
                                   std::span<const uint8_t> report, AbsoluteSample& out) {
  if (report.empty()) return ReportOutcome::kMalformed;
  std::span<const uint8_t> data = report;
  if (layout.uses_report_ids) {
    if (report[0] != layout.report_id) return ReportOutcome::kOtherReport;
    data = report.subspan(1);
  }
  if (report.size() < layout.report_bytes) return ReportOutcome::kMalformed;
  auto normalized = [&](const HidField& field) {
    const double v = static_cast<double>(extractField(data, field));
    const double t =
        (v - field.logical_min) / (static_cast<double>(field.logical_max) - field.logical_min);
    return std::clamp(t, 0.0, 1.0);
  };
  out.x = normalized(layout.x);
  out.y = normalized(layout.y);
  out.buttons = 0;
  for (const HidButton& b : layout.buttons) {
    if (extractField(data, HidField{b.bit_offset, 1, 0, 1, false})) out.buttons |= 1u << b.button;
  }
  return ReportOutcome::kSample;
}

}  // namespace metawall::usb
