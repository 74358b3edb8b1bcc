// Prep kernels on the same meshes in one run, so that ratios between them hold on a noisy,
// shared machine: meshoptimizer's simplifier against OpenMesh's decimater (docs/ARCHITECTURE.md
// says about 35x), marching cubes, and dealing partitions. End-to-end prep timing is in run.sh.
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <map>
#include <thread>

#include "metawall/mesh/partitioner.h"
#include "metawall/mesh/simplify.h"
#include "metawall/mesh/synthetic.h"

namespace {

using metawall::mesh::Simplifier;
using metawall::mesh::TriangleMesh;

// One synthetic mesh per size, built once; every benchmark of that size uses the same mesh.
const TriangleMesh& skeleton(uint64_t triangles) {
  static std::map<uint64_t, TriangleMesh> meshes;
  auto it = meshes.find(triangles);
  if (it == meshes.end()) {
    auto m = metawall::mesh::makeSynthetic("skeleton", triangles, 2);
    if (!m) std::abort();
    metawall::mesh::computeVertexNormals(*m);
    it = meshes.emplace(triangles, std::move(*m)).first;
  }
  return it->second;
}

void simplify(benchmark::State& state, Simplifier which) {
  const TriangleMesh& mesh = skeleton(static_cast<uint64_t>(state.range(0)));
  const uint64_t target = mesh.triangleCount() / 5;
  for (auto _ : state) {
    auto lod = metawall::mesh::simplifyTo(mesh, target, which);
    if (!lod) state.SkipWithError(lod.error().message().c_str());
    benchmark::DoNotOptimize(lod);
  }
  state.counters["triangles_in_per_s"] = benchmark::Counter(
      static_cast<double>(mesh.triangleCount()), benchmark::Counter::kIsIterationInvariantRate);
}

void BM_SimplifyMeshoptimizer(benchmark::State& state) {
  simplify(state, Simplifier::kMeshoptimizer);
}
void BM_SimplifyOpenMesh(benchmark::State& state) {
  simplify(state, Simplifier::kOpenMesh);
}
BENCHMARK(BM_SimplifyMeshoptimizer)->Arg(200000)->Unit(benchmark::kMillisecond)->Iterations(2);
BENCHMARK(BM_SimplifyOpenMesh)->Arg(200000)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_Synthetic(benchmark::State& state) {
  for (auto _ : state) {
    auto m = metawall::mesh::makeSynthetic("skeleton", static_cast<uint64_t>(state.range(0)),
                                           std::max(1u, std::thread::hardware_concurrency()));
    benchmark::DoNotOptimize(m);
  }
  state.counters["triangles_per_s"] = benchmark::Counter(
      static_cast<double>(state.range(0)), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_Synthetic)->Arg(1000000)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_DealPartitions(benchmark::State& state) {
  const TriangleMesh& mesh = skeleton(1000000);
  for (auto _ : state) {
    auto parts = metawall::mesh::dealPartitions(mesh, 10, static_cast<uint32_t>(state.range(0)));
    benchmark::DoNotOptimize(parts);
  }
  state.counters["triangles_per_s"] = benchmark::Counter(
      static_cast<double>(mesh.triangleCount()), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_DealPartitions)->Arg(1)->Arg(128)->Unit(benchmark::kMillisecond)->Iterations(2);

}  // namespace

BENCHMARK_MAIN();
