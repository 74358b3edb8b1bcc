// Which state a handheld sends at each tick of its send timer, for the paths that play by
// themselves (--orbit, --script). Pure functions of the tick and the elapsed time, so that the
// timing rules (interfaces.md "handheld") are tested without sockets or clocks.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "metawall/handheld/handheld_state.h"
#include "metawall/handheld/script.h"

namespace metawall::handheld {

struct PathStep {
  HandheldState state;
  // HandheldPacket.frame: > 0 when frame-locked (the state applies from that frame on), else 0.
  uint64_t frame = 0;
  // The path has reached its last state; later ticks re-send it (so the device stays fresh).
  bool at_end = false;
};

// Tick `tick` (0-based, one per packet) of the orbit. `frames` = number of orbit frames to play
// (0: kOrbitFrames when frame-locked, endless otherwise). Frame-locked: tick i sends
// orbitState(i) with frame i + 1 for i < frames; later ticks re-send frame `frames`. Not
// frame-locked: tick i sends orbitState(i) (looping) with frame 0, until `frames` (if > 0) have
// been sent; later ticks re-send the last. `stride` k > 1 plays every k-th orbit frame: tick i
// sends orbitState(i * k) (frame numbers as before), a sample of the whole orbit in fewer frames.
PathStep orbitStep(uint64_t tick, uint64_t frames, bool frame_locked, uint64_t stride = 1);

// Tick `tick`, `elapsed_s` seconds after the first tick, of a script (rows not empty). Only the
// first `frames` rows are played when frames > 0. Frame-locked: tick i sends row i with frame
// i + 1; later ticks re-send the last row with its frame. Otherwise the script follows its t_s
// column: the newest row whose t_s <= elapsed_s (the first row before its time), frame 0;
// at_end once the last row's time has come.
PathStep scriptStep(const std::vector<ScriptRow>& rows, uint64_t tick, double elapsed_s,
                    uint64_t frames, bool frame_locked);

// A script played in real time (--realtime: an eye tracker's trace at its own sample rate, not
// frame-locked): tick i sends row i, due at its t_s (scriptDue, for HandheldClient's schedule);
// after the last of the first `frames` rows (all when 0) the last is re-sent, at_end.
PathStep realtimeStep(const std::vector<ScriptRow>& rows, uint64_t tick, uint64_t frames);
std::optional<double> realtimeDue(const std::vector<ScriptRow>& rows, uint64_t tick,
                                  uint64_t frames);

}  // namespace metawall::handheld
