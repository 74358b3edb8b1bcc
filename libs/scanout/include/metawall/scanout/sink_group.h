// SinkGroup: several sinks behind one, for a daemon with several `--out` flags or a movie per tile.
#pragma once

#include <memory>
#include <vector>

#include "metawall/scanout/sink.h"

namespace metawall::scanout {

// Owns its sinks and calls each in the order added. present() and finish() call every sink even
// when one fails, and return the first error (with the count of further ones), so one broken
// output does not starve the others.
class SinkGroup final : public Sink {
 public:
  SinkGroup() = default;
  explicit SinkGroup(std::vector<std::unique_ptr<Sink>> sinks);
  void add(std::unique_ptr<Sink> sink);
  size_t size() const { return sinks_.size(); }

  core::Status present(uint64_t frame, std::span<const TileView> tiles) override;
  core::Status finish() override;
  std::string name() const override;  // the names joined by ", "

 private:
  std::vector<std::unique_ptr<Sink>> sinks_;
};

}  // namespace metawall::scanout
