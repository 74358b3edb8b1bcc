// Fuzz target: the USB pointer decoders (libs/usb), which read bytes a device sends: a HID report
// descriptor and then interrupt reports. The input is split at its first byte n: the next n bytes
// are a report descriptor, the rest one report. Whatever the bytes, parsing returns a layout or an
// error without over-reading; a parsed layout stays inside the report it declares; a decoded
// report is normalized to [0, 1]; a boot-mouse report is parsed or refused.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>

#include "metawall/usb/boot_mouse.h"
#include "metawall/usb/hid_descriptor.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace metawall::usb;
  if (size == 0) return 0;
  const size_t split = std::min<size_t>(data[0], size - 1);
  const std::span<const uint8_t> descriptor(data + 1, split);
  const std::span<const uint8_t> report(data + 1 + split, size - 1 - split);

  BootMouseReport mouse;
  (void)parseBootMouseReport(report, mouse);

  auto layout = parseAbsolutePointerLayout(descriptor);
  if (!layout.ok()) return 0;
  const size_t data_bits = (layout->report_bytes - (layout->uses_report_ids ? 1 : 0)) * 8;
  for (const HidField* f : {&layout->x, &layout->y}) {
    if (f->bit_size == 0 || f->bit_size > 32 || f->bit_offset + f->bit_size > data_bits) {
      std::abort();
    }
  }
  AbsoluteSample sample;
  if (decodeAbsoluteReport(*layout, report, sample) == ReportOutcome::kSample) {
    if (!(sample.x >= 0 && sample.x <= 1 && sample.y >= 0 && sample.y <= 1)) std::abort();
  }
  return 0;
}
