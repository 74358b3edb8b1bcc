// HID report descriptors shared by the libs/usb unit tests and the umockdev tests
// (tests/integration/usb). Item by item as USB HID 1.11 section 6.2.2 spells them.
#pragma once

#include <cstdint>
#include <vector>

namespace metawall::usb::testing {

// QEMU's usb-tablet: 3 buttons + 5 pad bits, X and Y absolute 16-bit 0..0x7FFF, a relative
// wheel; no report ids. Report: buttons, X lo, X hi, Y lo, Y hi, wheel (6 bytes).
inline const std::vector<uint8_t> kQemuTabletDescriptor{
    0x05, 0x01,        // Usage Page (Generic Desktop)
    0x09, 0x02,        // Usage (Mouse)
    0xA1, 0x01,        // Collection (Application)
    0x09, 0x01,        //   Usage (Pointer)
    0xA1, 0x00,        //   Collection (Physical)
    0x05, 0x09,        //     Usage Page (Button)
    0x19, 0x01,        //     Usage Minimum (1)
    0x29, 0x03,        //     Usage Maximum (3)
    0x15, 0x00,        //     Logical Minimum (0)
    0x25, 0x01,        //     Logical Maximum (1)
    0x95, 0x03,        //     Report Count (3)
    0x75, 0x01,        //     Report Size (1)
    0x81, 0x02,        //     Input (Data, Variable, Absolute)
    0x95, 0x01,        //     Report Count (1)
    0x75, 0x05,        //     Report Size (5)
    0x81, 0x01,        //     Input (Constant)
    0x05, 0x01,        //     Usage Page (Generic Desktop)
    0x09, 0x30,        //     Usage (X)
    0x09, 0x31,        //     Usage (Y)
    0x15, 0x00,        //     Logical Minimum (0)
    0x26, 0xFF, 0x7F,  //     Logical Maximum (32767)
    0x35, 0x00,        //     Physical Minimum (0)
    0x46, 0xFF, 0x7F,  //     Physical Maximum (32767)
    0x75, 0x10,        //     Report Size (16)
    0x95, 0x02,        //     Report Count (2)
    0x81, 0x02,        //     Input (Data, Variable, Absolute)
    0x05, 0x01,        //     Usage Page (Generic Desktop)
    0x09, 0x38,        //     Usage (Wheel)
    0x15, 0x81,        //     Logical Minimum (-127)
    0x25, 0x7F,        //     Logical Maximum (127)
    0x35, 0x00,        //     Physical Minimum (0)
    0x45, 0x00,        //     Physical Maximum (0)
    0x75, 0x08,        //     Report Size (8)
    0x95, 0x01,        //     Report Count (1)
    0x81, 0x06,        //     Input (Data, Variable, Relative)
    0xC0,              //   End Collection
    0xC0,              // End Collection
};

// A pen tablet with two reports: report 1 is a relative mouse (buttons, X, Y relative), report 2
// the pen: Tip Switch, Barrel Switch, 6 pad bits, X 0..20000 and Y 0..12000 (16-bit, given as
// a Usage Minimum/Maximum range under Push/Pop), then a 2-byte vendor field. Report 2 is 8 bytes
// with its id: 02, switches, X lo, X hi, Y lo, Y hi, v, v.
inline const std::vector<uint8_t> kPenTabletDescriptor{
    0x05, 0x01,        // Usage Page (Generic Desktop)
    0x09, 0x02,        // Usage (Mouse)
    0xA1, 0x01,        // Collection (Application)
    0x85, 0x01,        //   Report ID (1)
    0x05, 0x09,        //   Usage Page (Button)
    0x19, 0x01,        //   Usage Minimum (1)
    0x29, 0x02,        //   Usage Maximum (2)
    0x15, 0x00,        //   Logical Minimum (0)
    0x25, 0x01,        //   Logical Maximum (1)
    0x75, 0x01,        //   Report Size (1)
    0x95, 0x08,        //   Report Count (8)
    0x81, 0x02,        //   Input (Data, Variable, Absolute)
    0x05, 0x01,        //   Usage Page (Generic Desktop)
    0x09, 0x30,        //   Usage (X)
    0x09, 0x31,        //   Usage (Y)
    0x15, 0x81,        //   Logical Minimum (-127)
    0x25, 0x7F,        //   Logical Maximum (127)
    0x75, 0x08,        //   Report Size (8)
    0x95, 0x02,        //   Report Count (2)
    0x81, 0x06,        //   Input (Data, Variable, Relative)
    0xC0,              // End Collection
    0x05, 0x0D,        // Usage Page (Digitizer)
    0x09, 0x02,        // Usage (Pen)
    0xA1, 0x01,        // Collection (Application)
    0x85, 0x02,        //   Report ID (2)
    0x09, 0x20,        //   Usage (Stylus)
    0xA1, 0x00,        //   Collection (Physical)
    0x09, 0x42,        //     Usage (Tip Switch)
    0x09, 0x44,        //     Usage (Barrel Switch)
    0x15, 0x00,        //     Logical Minimum (0)
    0x25, 0x01,        //     Logical Maximum (1)
    0x75, 0x01,        //     Report Size (1)
    0x95, 0x02,        //     Report Count (2)
    0x81, 0x02,        //     Input (Data, Variable, Absolute)
    0x95, 0x06,        //     Report Count (6)
    0x81, 0x03,        //     Input (Constant, Variable)
    0xA4,              //     Push
    0x05, 0x01,        //     Usage Page (Generic Desktop)
    0x75, 0x10,        //     Report Size (16)
    0x95, 0x01,        //     Report Count (1)
    0x09, 0x30,        //     Usage (X)
    0x26, 0x20, 0x4E,  //     Logical Maximum (20000)
    0x81, 0x02,        //     Input (Data, Variable, Absolute)
    0x19, 0x31,        //     Usage Minimum (Y)
    0x29, 0x31,        //     Usage Maximum (Y)
    0x26, 0xE0, 0x2E,  //     Logical Maximum (12000)
    0x81, 0x02,        //     Input (Data, Variable, Absolute)
    0xB4,              //     Pop
    0x06, 0x00, 0xFF,  //     Usage Page (Vendor 0xFF00)
    0x09, 0x01,        //     Usage (1)
    0x75, 0x10,        //     Report Size (16)
    0x95, 0x01,        //     Report Count (1)
    0x81, 0x02,        //     Input (Data, Variable, Absolute)
    0xC0,              //   End Collection
    0xC0,              // End Collection
};

// A touch screen with signed, centred coordinates (-2048..2047, 12 bits each, packed) and a
// 32-bit extended X usage (page in the high half): report id 3, tip switch + 7 pad bits, X, Y
// (3 bytes for both), contact count. 6 bytes with its id.
inline const std::vector<uint8_t> kSignedTouchDescriptor{
    0x05, 0x0D,                    // Usage Page (Digitizer)
    0x09, 0x04,                    // Usage (Touch Screen)
    0xA1, 0x01,                    // Collection (Application)
    0x85, 0x03,                    //   Report ID (3)
    0x09, 0x22,                    //   Usage (Finger)
    0xA1, 0x02,                    //   Collection (Logical)
    0x09, 0x42,                    //     Usage (Tip Switch)
    0x15, 0x00,                    //     Logical Minimum (0)
    0x25, 0x01,                    //     Logical Maximum (1)
    0x75, 0x01,                    //     Report Size (1)
    0x95, 0x01,                    //     Report Count (1)
    0x81, 0x02,                    //     Input (Data, Variable, Absolute)
    0x95, 0x07,                    //     Report Count (7)
    0x81, 0x03,                    //     Input (Constant)
    0x0B, 0x30, 0x00, 0x01, 0x00,  //     Usage (Generic Desktop X, extended)
    0x0B, 0x31, 0x00, 0x01, 0x00,  //     Usage (Generic Desktop Y, extended)
    0x16, 0x00, 0xF8,              //     Logical Minimum (-2048)
    0x26, 0xFF, 0x07,              //     Logical Maximum (2047)
    0x75, 0x0C,                    //     Report Size (12)
    0x95, 0x02,                    //     Report Count (2)
    0x81, 0x02,                    //     Input (Data, Variable, Absolute)
    0xC0,                          //   End Collection
    0x09, 0x54,                    //   Usage (Contact Count)
    0x15, 0x00,                    //   Logical Minimum (0)
    0x25, 0x0A,                    //   Logical Maximum (10)
    0x75, 0x08,                    //   Report Size (8)
    0x95, 0x01,                    //   Report Count (1)
    0x81, 0x02,                    //   Input (Data, Variable, Absolute)
    0xC0,                          // End Collection
};

// A plain report-protocol mouse: relative X/Y only, so no absolute pointer.
inline const std::vector<uint8_t> kRelativeMouseDescriptor{
    0x05, 0x01, 0x09, 0x02, 0xA1, 0x01, 0x09, 0x01, 0xA1, 0x00, 0x05, 0x09, 0x19,
    0x01, 0x29, 0x03, 0x15, 0x00, 0x25, 0x01, 0x95, 0x03, 0x75, 0x01, 0x81, 0x02,
    0x95, 0x01, 0x75, 0x05, 0x81, 0x01, 0x05, 0x01, 0x09, 0x30, 0x09, 0x31, 0x15,
    0x81, 0x25, 0x7F, 0x75, 0x08, 0x95, 0x02, 0x81, 0x06, 0xC0, 0xC0,
};

}  // namespace metawall::usb::testing
