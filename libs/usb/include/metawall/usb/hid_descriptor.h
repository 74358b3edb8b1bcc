// Absolute pointers (tablets, touch digitizers, touch screens): the layout of their input report
// as the device's own HID report descriptor declares it (USB HID 1.11 section 6.2.2), so that any
// tablet works without a table of known devices. Pure: no libusb, no I/O.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "metawall/core/result.h"

namespace metawall::usb {

// One variable input field of a report, located in the report's data (after the report id byte,
// when the device uses report ids). HID packs fields little-endian, least significant bit first.
struct HidField {
  uint32_t bit_offset = 0;  // from the first data bit of the report
  uint32_t bit_size = 0;    // 1..32
  int32_t logical_min = 0;  // the range the device reports in (HID Logical Minimum / Maximum)
  int32_t logical_max = 0;
  bool is_signed = false;  // logical_min < 0: the field is two's complement and sign-extended
};

// One button bit of the report: HID Button page usage n is button n-1; a digitizer's Tip Switch
// is button 0 and its Barrel Switch button 1 where no Button usage takes those bits.
struct HidButton {
  uint32_t bit_offset = 0;
  uint32_t button = 0;  // bit index in PointerUpdate::buttons, < 32
};

// Where an absolute pointer's X and Y (Generic Desktop usages X 0x30 and Y 0x31, absolute, in
// one input report) and its buttons live.
struct AbsolutePointerLayout {
  bool uses_report_ids = false;  // every report starts with a report id byte
  uint8_t report_id = 0;         // the id of the report carrying X/Y (0 when !uses_report_ids)
  size_t report_bytes = 0;       // length of that report in bytes, the id byte included
  HidField x, y;
  std::vector<HidButton> buttons;
};

// Parses a report descriptor (the HID class descriptor 0x22 of the interface) and returns the
// layout of the first input report that carries both absolute X and absolute Y. Short items,
// Push/Pop, Usage lists and Usage Minimum/Maximum ranges, extended (32-bit) usages and report ids
// are understood; long items are skipped. Errors name the byte offset, e.g. "report descriptor
// byte 17: item truncated", or say that no absolute X/Y input exists. Never reads past
// `descriptor`.
core::Result<AbsolutePointerLayout> parseAbsolutePointerLayout(std::span<const uint8_t> descriptor);

// One decoded absolute report: position normalized to [0, 1] over the logical range (clamped,
// origin top-left as the device reports it), buttons as in PointerUpdate.
struct AbsoluteSample {
  double x = 0, y = 0;
  uint32_t buttons = 0;
};

enum class ReportOutcome {
  kSample,       // `out` was filled
  kOtherReport,  // a well-formed report with another report id (e.g. a feature or vendor report)
  kMalformed,    // shorter than the layout needs, or empty; `out` untouched
};

// Decodes one interrupt IN report with `layout`. Longer reports than the layout are accepted
// (devices pad); shorter ones are malformed. Never reads past `report`.
ReportOutcome decodeAbsoluteReport(const AbsolutePointerLayout& layout,
                                   std::span<const uint8_t> report, AbsoluteSample& out);

// The value of `field` in `data` (the report's data bytes, after any report id), sign-extended
// when field.is_signed. Precondition: the field lies within `data`.
int64_t extractField(std::span<const uint8_t> data, const HidField& field);

}  // namespace metawall::usb
