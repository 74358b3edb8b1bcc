#include "metawall/scanout/sink_group.h"

#include <optional>

#include <fmt/format.h>

namespace metawall::scanout {
namespace {

// Keeps the first error and counts the rest.
class FirstError {
 public:
  void add(const core::Status& status) {
    if (status) return;
    if (!first_) {
      first_ = status.error();
    } else {
      ++more_;
    }
  }
  core::Status result() const {
    if (!first_) return {};
    if (more_ == 0) return *first_;
    return core::Error(fmt::format("{} (and {} more failing output(s))", first_->message(), more_));
  }

 private:
  std::optional<core::Error> first_;
  int more_ = 0;
};

}  // namespace

SinkGroup::SinkGroup(std::vector<std::unique_ptr<Sink>> sinks) : sinks_(std::move(sinks)) {}

void SinkGroup::add(std::unique_ptr<Sink> sink) {
  sinks_.push_back(std::move(sink));
}

core::Status SinkGroup::present(uint64_t frame, std::span<const TileView> tiles) {
  FirstError errors;
  for (auto& sink : sinks_) errors.add(sink->present(frame, tiles));
  return errors.result();
}

core::Status SinkGroup::finish() {
  FirstError errors;
  for (auto& sink : sinks_) errors.add(sink->finish());
  return errors.result();
}

std::string SinkGroup::name() const {
  std::string out;
  for (const auto& sink : sinks_) {
    if (!out.empty()) out += ", ";
    out += sink->name();
  }
  return out;
}

}  // namespace metawall::scanout
