#include "metawall/usb/hid_descriptor.h"

#include <gtest/gtest.h>

#include <random>

#include "test_descriptors.h"

namespace metawall::usb {
namespace {

using testing::kPenTabletDescriptor;
using testing::kQemuTabletDescriptor;
using testing::kRelativeMouseDescriptor;
using testing::kSignedTouchDescriptor;

AbsolutePointerLayout parsed(const std::vector<uint8_t>& descriptor) {
  auto layout = parseAbsolutePointerLayout(descriptor);
  EXPECT_TRUE(layout.ok()) << layout.error().message();
  return layout.ok() ? *layout : AbsolutePointerLayout{};
}

TEST(HidDescriptor, FindsTheQemuTabletLayoutWithoutReportIds) {
  const AbsolutePointerLayout l = parsed(kQemuTabletDescriptor);
  EXPECT_FALSE(l.uses_report_ids);
  EXPECT_EQ(l.report_bytes, 6u);
  EXPECT_EQ(l.x.bit_offset, 8u);
  EXPECT_EQ(l.x.bit_size, 16u);
  EXPECT_EQ(l.x.logical_min, 0);
  EXPECT_EQ(l.x.logical_max, 32767);
  EXPECT_FALSE(l.x.is_signed);
  EXPECT_EQ(l.y.bit_offset, 24u);
  ASSERT_EQ(l.buttons.size(), 3u);
  EXPECT_EQ(l.buttons[2].bit_offset, 2u);
  EXPECT_EQ(l.buttons[2].button, 2u);
}

TEST(HidDescriptor, PicksTheReportWithAbsoluteXYAmongSeveralReportIds) {
  const AbsolutePointerLayout l = parsed(kPenTabletDescriptor);
  EXPECT_TRUE(l.uses_report_ids);
  EXPECT_EQ(l.report_id, 2);
  EXPECT_EQ(l.report_bytes, 8u);
  EXPECT_EQ(l.x.bit_offset, 8u);
  EXPECT_EQ(l.x.logical_max, 20000);
  EXPECT_EQ(l.y.bit_offset, 24u);
  EXPECT_EQ(l.y.logical_max, 12000);
  ASSERT_EQ(l.buttons.size(), 2u);  // tip switch -> 0, barrel switch -> 1
  EXPECT_EQ(l.buttons[0].button, 0u);
  EXPECT_EQ(l.buttons[1].button, 1u);
  EXPECT_EQ(l.buttons[1].bit_offset, 1u);
}

TEST(HidDescriptor, UnderstandsExtendedUsagesAndSignedPackedFields) {
  const AbsolutePointerLayout l = parsed(kSignedTouchDescriptor);
  EXPECT_EQ(l.report_id, 3);
  EXPECT_EQ(l.report_bytes, 6u);
  EXPECT_EQ(l.x.bit_offset, 8u);
  EXPECT_EQ(l.x.bit_size, 12u);
  EXPECT_EQ(l.y.bit_offset, 20u);
  EXPECT_TRUE(l.x.is_signed);
  EXPECT_EQ(l.x.logical_min, -2048);
  EXPECT_EQ(l.x.logical_max, 2047);
}

TEST(HidDescriptor, ReadsAnUnsignedLogicalMaximumWrittenWithTheSignBitSet) {
  // Logical Minimum 0, Logical Maximum 0xFFFF in two bytes: 65535, not -1.
  const std::vector<uint8_t> d{0x05, 0x01, 0x09, 0x30, 0x09, 0x31, 0x15, 0x00, 0x26,
                               0xFF, 0xFF, 0x75, 0x10, 0x95, 0x02, 0x81, 0x02};
  const AbsolutePointerLayout l = parsed(d);
  EXPECT_EQ(l.x.logical_max, 65535);
  EXPECT_FALSE(l.x.is_signed);
  AbsoluteSample s;
  const std::vector<uint8_t> report{0xFF, 0xFF, 0x00, 0x00};
  ASSERT_EQ(decodeAbsoluteReport(l, report, s), ReportOutcome::kSample);
  EXPECT_DOUBLE_EQ(s.x, 1.0);
  EXPECT_DOUBLE_EQ(s.y, 0.0);
}

TEST(HidDescriptor, RejectsADescriptorWithOnlyRelativeMotion) {
  auto layout = parseAbsolutePointerLayout(kRelativeMouseDescriptor);
  ASSERT_FALSE(layout.ok());
  EXPECT_NE(layout.error().message().find("absolute X and Y"), std::string::npos);
}

TEST(HidDescriptor, NamesTheByteOfATruncatedItem) {
  // Logical Maximum announcing two data bytes with one left.
  const std::vector<uint8_t> d{0x05, 0x01, 0x09, 0x30, 0x26, 0xFF};
  auto layout = parseAbsolutePointerLayout(d);
  ASSERT_FALSE(layout.ok());
  EXPECT_EQ(layout.error().message(), "report descriptor byte 4: item truncated");
}

TEST(HidDescriptor, RejectsPopWithoutPushAndOversizedFields) {
  EXPECT_FALSE(parseAbsolutePointerLayout(std::vector<uint8_t>{0xB4}).ok());
  const std::vector<uint8_t> wide{0x05, 0x01, 0x09, 0x30, 0x75, 0x21, 0x95, 0x01, 0x81, 0x02};
  auto layout = parseAbsolutePointerLayout(wide);
  ASSERT_FALSE(layout.ok());
  EXPECT_NE(layout.error().message().find("more than 32 bits"), std::string::npos);
}

TEST(HidDescriptor, EveryTruncationOfARealDescriptorIsHandled) {
  // Loops over every prefix: a parser that over-reads trips ASan here.
  for (const auto* d : {&kQemuTabletDescriptor, &kPenTabletDescriptor, &kSignedTouchDescriptor}) {
    for (size_t n = 0; n < d->size(); ++n) {
      std::vector<uint8_t> prefix(d->begin(), d->begin() + static_cast<std::ptrdiff_t>(n));
      auto layout = parseAbsolutePointerLayout(prefix);
      if (layout.ok()) {
        EXPECT_GE(layout->report_bytes, 1u);
      }
    }
  }
}

TEST(HidDescriptor, RandomBytesNeverCrashTheParser) {
  std::mt19937 rng(1234);
  for (int i = 0; i < 2000; ++i) {
    std::vector<uint8_t> d(rng() % 96);
    for (auto& b : d) b = static_cast<uint8_t>(rng());
    auto layout = parseAbsolutePointerLayout(d);
    if (layout.ok()) {
      // A layout's fields always lie inside its report.
      const size_t data_bits = (layout->report_bytes - (layout->uses_report_ids ? 1 : 0)) * 8;
      EXPECT_LE(layout->x.bit_offset + layout->x.bit_size, data_bits);
      EXPECT_LE(layout->y.bit_offset + layout->y.bit_size, data_bits);
      std::vector<uint8_t> report(layout->report_bytes, 0xA5);
      if (layout->uses_report_ids) report[0] = layout->report_id;
      AbsoluteSample s;
      ASSERT_EQ(decodeAbsoluteReport(*layout, report, s), ReportOutcome::kSample);
      EXPECT_GE(s.x, 0.0);
      EXPECT_LE(s.x, 1.0);
    }
  }
}

TEST(AbsoluteReport, DecodesQemuTabletReports) {
  const AbsolutePointerLayout l = parsed(kQemuTabletDescriptor);
  AbsoluteSample s;
  const std::vector<uint8_t> r{0x05, 0xFF, 0x3F, 0xFF, 0x7F, 0x00};
  ASSERT_EQ(decodeAbsoluteReport(l, r, s), ReportOutcome::kSample);
  EXPECT_DOUBLE_EQ(s.x, 16383.0 / 32767.0);
  EXPECT_DOUBLE_EQ(s.y, 1.0);
  EXPECT_EQ(s.buttons, 0x05u);
}

TEST(AbsoluteReport, DecodesThePenReportAndSkipsOtherReportIds) {
  const AbsolutePointerLayout l = parsed(kPenTabletDescriptor);
  AbsoluteSample s;
  // X = 5000 (0x1388), Y = 9000 (0x2328), tip and barrel down.
  const std::vector<uint8_t> pen{0x02, 0x03, 0x88, 0x13, 0x28, 0x23, 0x00, 0x00};
  ASSERT_EQ(decodeAbsoluteReport(l, pen, s), ReportOutcome::kSample);
  EXPECT_DOUBLE_EQ(s.x, 0.25);
  EXPECT_DOUBLE_EQ(s.y, 0.75);
  EXPECT_EQ(s.buttons, 0x03u);
  const std::vector<uint8_t> mouse{0x01, 0x00, 0x05, 0x05};
  EXPECT_EQ(decodeAbsoluteReport(l, mouse, s), ReportOutcome::kOtherReport);
}

TEST(AbsoluteReport, ClampsValuesOutsideTheLogicalRange) {
  const AbsolutePointerLayout l = parsed(kPenTabletDescriptor);
  AbsoluteSample s;
  const std::vector<uint8_t> pen{0x02, 0x00, 0xFF, 0xFF, 0xFF, 0xFF, 0x00, 0x00};
  ASSERT_EQ(decodeAbsoluteReport(l, pen, s), ReportOutcome::kSample);
  EXPECT_DOUBLE_EQ(s.x, 1.0);
  EXPECT_DOUBLE_EQ(s.y, 1.0);
}

TEST(AbsoluteReport, DecodesSignedPackedCoordinates) {
  const AbsolutePointerLayout l = parsed(kSignedTouchDescriptor);
  AbsoluteSample s;
  // X = -2048 (0x800), Y = 1023 (0x3FF): bits 8..19 and 20..31.
  const std::vector<uint8_t> r{0x03, 0x01, 0x00, 0xF8, 0x3F, 0x01};
  ASSERT_EQ(decodeAbsoluteReport(l, r, s), ReportOutcome::kSample);
  EXPECT_DOUBLE_EQ(s.x, 0.0);
  EXPECT_DOUBLE_EQ(s.y, (1023.0 + 2048.0) / 4095.0);
  EXPECT_EQ(s.buttons, 0x01u);
}

TEST(AbsoluteReport, ShortReportsAreMalformedAtEveryLength) {
  const AbsolutePointerLayout l = parsed(kPenTabletDescriptor);
  const std::vector<uint8_t> pen{0x02, 0x03, 0x88, 0x13, 0x28, 0x23, 0x00, 0x00};
  for (size_t n = 0; n < pen.size(); ++n) {
    AbsoluteSample s;
    s.x = 42;
    EXPECT_EQ(decodeAbsoluteReport(l, std::span(pen.data(), n), s), ReportOutcome::kMalformed) << n;
    EXPECT_EQ(s.x, 42) << "untouched";
  }
  std::vector<uint8_t> padded = pen;
  padded.resize(64, 0);
  AbsoluteSample s;
  EXPECT_EQ(decodeAbsoluteReport(l, padded, s), ReportOutcome::kSample);
}

}  // namespace
}  // namespace metawall::usb
