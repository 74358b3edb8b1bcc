#include "metawall/handheld/packet_sequencer.h"

#include <random>

#include "metawall/state/packet_codec.h"

namespace metawall::handheld {

uint64_t randomBootId() {
  std::random_device random;  // the kernel's source: two handhelds that start together differ
  uint64_t id = 0;
  while (id == 0) id = (uint64_t{random()} << 32) ^ uint64_t { random() };
  return id;
}

void PacketSequencer::next(const HandheldState& state, uint64_t frame, uint64_t send_time_us,
                           v1::HandheldPacket& out) {
  out.Clear();
  out.set_version(state::kWireVersion);
  out.set_device_id(device_id_);
  out.set_boot_id(boot_id_);
  out.set_sequence(++sequence_);
  out.set_send_time_us(send_time_us);
  out.set_gaze_x(static_cast<float>(state.gaze_x));
  out.set_gaze_y(static_cast<float>(state.gaze_y));
  for (const wall::Axis2& a : state.axes) {
    v1::Axis2* axis = out.add_axes();
    axis->set_x(static_cast<float>(a.x));
    axis->set_y(static_cast<float>(a.y));
  }
  out.set_zoom(static_cast<float>(state.zoom));
  out.set_buttons(state.buttons);
  out.set_frame(frame);
}

}  // namespace metawall::handheld
