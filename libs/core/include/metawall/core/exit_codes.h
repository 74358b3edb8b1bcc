// Exit codes every metawall program uses, so that scripts, the launcher and systemd read them
// alike. A program may add its own above these (metawall-launch: 128 + the signal, 130 / 143
// after SIGINT / SIGTERM).
#pragma once

namespace metawall::core {

inline constexpr int kExitFailure = 1;  // ran, but something failed (a sink, a query, a daemon)
inline constexpr int kExitUsage = 2;    // bad command line
inline constexpr int kExitSetup = 3;    // bad input before running: files, options, sockets, GL

}  // namespace metawall::core
