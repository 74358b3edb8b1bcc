// Which frame-locked packets a handheld that follows the wall (metawall-handheld --follow) sends
// at each tick of its timer. Pure: stated's answers and the ticks come in as calls, frame numbers
// go out, so the rules are tested without sockets or clocks.
//
// Why. stated keeps a device's frame-locked packets pending until their frames are latched, at
// most 4096 per device (the oldest dropped first; libs/state device_table.h). A handheld that
// sent its whole path at once would lose the frames beyond that on a long run, and one whose
// stated restarted would leave every pending frame without its packet. Following the wall, it
// sends only frames up to newest_latched + window (StatedStats.newest_latched_frame), so what is
// pending stays bounded whatever the run's length, and it sends the window again from the first
// frame not latched yet when stated is new (another StatedStats.instance) or when its stats
// stream to stated was (re)established: packets sent to a stated that was not there, or is gone,
// are lost.
//
// Rules, with newest = the newest latched frame stated reported (0 before it reported any, and
// for a stated that latched none), last = the path's last frame, and the window's top =
// min(newest + window, last):
//   - A tick sends the frames not sent yet up to the top, in order, at most max_per_tick of
//     them, so that a window sent at once (at the start, after a restart) is spread over a few
//     ticks: far within stated's per-source burst (2,000 packets by default) and its socket
//     buffer.
//   - A tick with no such frame sends one frame of [min(newest + 1, last), top] again, the next
//     one round: it keeps the device fresh at stated (stale after 2 s without a packet) and
//     makes good a datagram that was lost. Every packet of a frame carries the same state, and
//     stated keeps the newer of two packets for one frame, so sending a frame again changes
//     nothing else.
//   - Stats from a new instance, the first stats after reconnected(), or a newest below the one
//     reported before (the wall started over) start the window again: the next frame to send
//     becomes min(newest + 1, last). After the path's end, then, its last frame is sent again,
//     which every later frame shows.
//   - A newest beyond what was sent (the wall outran the handheld) skips to newest + 1: those
//     frames were latched without their packets and nothing can mend them.
// Threads: one owner.
#pragma once

#include <cstdint>
#include <vector>

namespace metawall::handheld {

struct FrameWindowOptions {
  uint64_t last_frame = 1;     // the path's last frame, >= 1 (frames 1..last_frame)
  uint64_t window = 256;       // frames sent ahead of the newest latched one, >= 1
  uint64_t max_per_tick = 32;  // packets one tick sends at most, >= 1
};

class FrameWindow {
 public:
  // Values below 1 are taken as 1, a last frame above 2^53 (the wall's largest frame number) as
  // 2^53.
  explicit FrameWindow(FrameWindowOptions options);

  // stated reported `newest_latched` (0: none) and `instance` (StatedStats fields 6 and 7).
  void onStats(uint64_t newest_latched, uint64_t instance);
  // The stream stated's stats come on was lost or established anew: whatever was sent since may
  // not have reached the stated that answers next, so its first stats start the window again.
  void reconnected();

  // The frames this tick sends, in order, into `out` (cleared first): never empty.
  void tick(std::vector<uint64_t>& out);

  // The newest latched frame stated reported (0 before any).
  uint64_t newestLatched() const { return newest_; }
  // The top of the window now: the highest frame that may be sent.
  uint64_t top() const;
  // The next frame not sent yet (top() + 1 when every frame up to the top went out).
  uint64_t nextFrame() const { return next_; }
  // How often the window was started again (new instance, reconnection, the wall started over).
  uint64_t restarts() const { return restarts_; }
  const FrameWindowOptions& options() const { return options_; }

 private:
  void restartAt(uint64_t newest);

  FrameWindowOptions options_;
  uint64_t newest_ = 0;
  uint64_t instance_ = 0;
  bool have_stats_ = false;
  bool restart_due_ = false;
  uint64_t next_ = 1;     // next frame not sent since the window (re)started
  uint64_t refresh_ = 1;  // next frame a tick without new frames sends again
  uint64_t restarts_ = 0;
};

}  // namespace metawall::handheld
