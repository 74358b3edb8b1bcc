// stated's snapshot latch in-process (Google Benchmark, make bench): a query for a new frame
// latches every device's newest state into one QueryResponse (the query's path; the retire that
// follows the reply is not timed). 1,000 devices, each with a state
// as the handhelds of tests/bench/stated.sh send it, against the baseline of copying the same
// number of bytes (what the latch cannot be faster than).
#include <benchmark/benchmark.h>

#include <cstring>
#include <string>

#include "metawall/state/packet_codec.h"
#include "metawall/state/state_service.h"

namespace {

using namespace metawall;

state::StateService makeService(uint32_t devices) {
  state::StateService service(state::StateServiceOptions{});
  v1::HandheldPacket packet;
  packet.set_version(state::kWireVersion);
  packet.set_boot_id(0x1815'2f3a'4b5c'6d7eull);
  for (int a = 0; a < 3; ++a) {
    auto* axis = packet.add_axes();
    axis->set_x(a == 0 ? 1.f : 0.f);
    axis->set_y(a == 1 ? 1.f : 0.f);
  }
  packet.set_zoom(1);
  std::string sealed;
  for (uint32_t d = 1; d <= devices; ++d) {
    packet.set_device_id(d);
    packet.set_sequence(1000 + d);
    packet.set_send_time_us(1'765'000'000'000'000ull + d);
    packet.set_gaze_x(static_cast<float>(d % 1000) / 1000.f);
    packet.set_gaze_y(0.5f);
    state::sealPacket(packet, nullptr, sealed);
    service.ingest(std::as_bytes(std::span(sealed.data(), sealed.size())), sealed.size(), d, 1,
                   1'765'000'000'000'000ull);
  }
  return service;
}

void BM_LatchSnapshot(benchmark::State& s) {
  const auto devices = static_cast<uint32_t>(s.range(0));
  state::StateService service = makeService(devices);
  v1::QueryRequest request;
  uint64_t frame = 0;
  size_t bytes = 0;
  for (auto _ : s) {
    request.set_snapshot_frame(++frame);
    const std::string_view response = service.answer(request, 2, 1'765'000'000'000'100ull).bytes;
    bytes = response.size();
    benchmark::DoNotOptimize(response.data());
    // stated moves the latch into its own memory after the reply is out, off the query's path.
    s.PauseTiming();
    service.retireLatch();
    s.ResumeTiming();
  }
  s.counters["bytes"] = static_cast<double>(bytes);
  s.SetBytesProcessed(static_cast<int64_t>(s.iterations() * bytes));
}
BENCHMARK(BM_LatchSnapshot)->Arg(10)->Arg(1000)->Unit(benchmark::kMicrosecond);

// Baseline: a copy of as many bytes as the 1,000-device response, into a fresh buffer each time
// as the latch does.
void BM_CopySnapshotBytes(benchmark::State& s) {
  state::StateService service = makeService(1000);
  v1::QueryRequest request;
  request.set_snapshot_frame(1);
  const std::string source(service.answer(request, 2, 1'765'000'000'000'100ull).bytes);
  for (auto _ : s) {
    std::string copy(source.size(), '\0');
    std::memcpy(copy.data(), source.data(), source.size());
    benchmark::DoNotOptimize(copy.data());
  }
  s.SetBytesProcessed(static_cast<int64_t>(s.iterations() * source.size()));
}
BENCHMARK(BM_CopySnapshotBytes)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
