// SIGTERM and SIGINT during a metawall-prep run: the directories it is building are removed and
// the process exits with 128 + the signal's number (143, 130), leaving no partial output.
//
// The long stages (extraction, simplification, the cluster hierarchies) run inside libs/mesh on
// several threads with no place to poll a flag, so the signals are not handled where they land:
// every thread blocks them and one thread waits for them with sigwait(), then removes what is
// registered and calls _exit(). That thread runs ordinary code, not a signal handler, so it may
// allocate and call std::filesystem; it holds the registry's lock to the end, so the pipeline
// cannot be halfway through the renames that commit a data set when it acts (CommitGuard).
#pragma once

#include <filesystem>
#include <mutex>

namespace metawall::prep {

// Blocks SIGINT and SIGTERM in the calling thread, and so in every thread started from it
// afterwards, and starts the thread that waits for them. Also makes std::terminate (an exception
// that escapes a worker thread) remove the registered directories before it aborts. Call once,
// at the top of main, before any other thread exists. Without it (a test calling runPrep) the
// registry below is kept but nothing acts on it.
void installInterruptCleanup();

// While it lives, `path` (and everything in it) is removed when a signal arrives.
class RemoveOnInterrupt {
 public:
  explicit RemoveOnInterrupt(std::filesystem::path path);
  ~RemoveOnInterrupt();
  RemoveOnInterrupt(const RemoveOnInterrupt&) = delete;
  RemoveOnInterrupt& operator=(const RemoveOnInterrupt&) = delete;

  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// Holds a signal off while it lives: the signal is acted on when it goes (the renames that put a
// data set in place happen whole or not at all, and a registered directory is not created again
// after the signal removed it). RemoveOnInterrupt may be used inside it.
class CommitGuard {
 public:
  CommitGuard();

 private:
  std::unique_lock<std::recursive_mutex> lock_;
};

}  // namespace metawall::prep
