// The orbit: a deterministic 720-frame path like the paper's movies, for demos, benchmarks and
// frame-for-frame comparisons of a foveated and a full-resolution run (metawall-launch
// --gaze orbit). Pure: the same frame always gives the same state, on every host.
#pragma once

#include "metawall/handheld/handheld_state.h"

namespace metawall::handheld {

inline constexpr int kOrbitFrames = 720;

// The state of orbit frame `frame` (0-based; taken modulo kOrbitFrames, negative frames too, so
// the path loops seamlessly: every component is periodic in 720 frames).
//
// Gaze: a 1:1 Lissajous figure whose phase drifts once round per orbit, so the gaze circles the
// wall 12 times while the figure turns from one diagonal through a circle to the other diagonal
// and back: it sweeps the whole wall and passes within 0.6% of the wall's size of every corner.
// Model: one full turn about the vertical axis, with a tilt of up to ±0.6 rad about the screen's x
// axis (2 cycles) and a roll of up to ±0.3 rad about the view axis (3 cycles): a rotation about
// more than one axis. Zoom: 2^sin, zooming in to 2 and out to 0.5 twice per orbit. Axis vectors
// have unit length in 3-D (scale 1); buttons are 0.
HandheldState orbitState(int frame);

}  // namespace metawall::handheld
