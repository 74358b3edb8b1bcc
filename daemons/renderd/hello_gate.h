// When a renderer says Hello on its compositor streams (docs/ARCHITECTURE.md data flow step 2:
// the master compositor grants frame 1 once every renderer said Hello to it).
//
// At start-up the master hears from us only once every compositor can take our fragments and we
// can ask stated for snapshots: a frame granted before we reach some compositor would be
// degraded there for no reason, and one granted before our query stream to stated is up would be
// drawn without its snapshot (the default view, not the frame's state). So the Hello to the
// master is held back until every other compositor has proved itself on its stream (the
// handshake, libs/auth handshake.h: only then do fragments go on it), stated's query stream is up
// and the master's stream is up, or until kHelloWait has passed since the master's stream came up
// (a compositor or stated that never comes up must not keep us from the master). The other
// compositors get their Hello as soon as they connect. Once the gate has opened, every Hello goes
// at once on every (re)connection: a compositor or the master restarted, and waiting for a dead
// compositor would stop the wall.
//
// Pure: the caller owns the streams, sends the Hellos and runs the kHelloWait timer as told.
// Threads: one owner.
#pragma once

#include <chrono>
#include <cstdint>
#include <vector>

namespace metawall::renderd {

// How long the master waits for our Hello at start-up while some compositor is unreachable.
inline constexpr std::chrono::seconds kHelloWait{3};

class HelloGate {
 public:
  // What the caller does after an event.
  struct Action {
    std::vector<uint32_t> hello;  // compositor ids to say Hello to, in this order (0: the master)
    enum class Wait { kKeep, kStart, kStop } wait = Wait::kKeep;  // the kHelloWait timer
  };

  // Compositor `id` (0: the master) connected. `all_ready`: the master's stream is up (this one's
  // included), every other compositor has proved itself, and stated's query stream is up.
  Action connected(uint32_t id, bool all_ready);
  // A compositor other than the master proved itself, or stated's query stream came up;
  // `all_ready` as above.
  Action proven(bool all_ready);

  // The kHelloWait timer fired. True when this opened the gate: the caller says Hello to the
  // master if its stream is up (and may log who is missing); false when it was open already.
  bool waitOver();

  // Every compositor was reached at once, or the wait ran out: Hellos are no longer held.
  bool open() const { return open_; }

 private:
  // Opens the gate: the master hears our Hello now and the timer stops.
  void open(Action& a);

  bool open_ = false;
};

}  // namespace metawall::renderd
