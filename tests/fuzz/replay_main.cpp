// Runs a libFuzzer target without libFuzzer, for `make test` under g++: every file of the seed
// corpus, then deterministic mutations of each (truncation at every length up to 4 KiB, byte
// flips, inserted and deleted bytes, splices of two seeds). Real coverage-guided fuzzing is
// `make fuzz` (clang, -fsanitize=fuzzer); this keeps every target exercised in CI.
//
//   <target>_replay CORPUS_DIR [MUTATIONS_PER_SEED]
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

void runOne(const std::string& bytes) {
  // A fresh heap copy of exactly `size` bytes, so an over-read is caught by ASan builds.
  std::vector<uint8_t> copy(bytes.begin(), bytes.end());
  LLVMFuzzerTestOneInput(copy.empty() ? nullptr : copy.data(), copy.size());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s CORPUS_DIR [MUTATIONS_PER_SEED]\n", argv[0]);
    return 2;
  }
  const long mutations = argc > 2 ? std::strtol(argv[2], nullptr, 10) : 2000;
  std::vector<std::string> seeds;
  for (const auto& entry : std::filesystem::directory_iterator(argv[1])) {
    if (!entry.is_regular_file()) continue;
    std::ifstream in(entry.path(), std::ios::binary);
    seeds.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  if (seeds.empty()) {
    std::fprintf(stderr, "%s: no seeds in %s\n", argv[0], argv[1]);
    return 2;
  }
  std::mt19937_64 rng(20261213);
  size_t runs = 0;
  runOne("");
  for (const auto& seed : seeds) {
    runOne(seed);
    for (size_t n = 0; n < seed.size() && n < 4096; ++n) {
      runOne(seed.substr(0, n));
      ++runs;
    }
    for (long i = 0; i < mutations; ++i) {
      std::string m = seed;
      const int edits = 1 + static_cast<int>(rng() % 4);
      for (int e = 0; e < edits; ++e) {
        const size_t at = m.empty() ? 0 : rng() % m.size();
        switch (rng() % 5) {
          case 0:
            if (!m.empty()) m[at] = static_cast<char>(m[at] ^ (1u << (rng() % 8)));
            break;
          case 1:
            if (!m.empty()) m[at] = static_cast<char>(rng());
            break;
          case 2:
            m.insert(at, 1, static_cast<char>(rng()));
            break;
          case 3:
            if (!m.empty()) m.erase(at, 1 + rng() % 8);
            break;
          default: {
            const std::string& other = seeds[rng() % seeds.size()];
            if (!other.empty()) m = m.substr(0, at) + other.substr(rng() % other.size());
          }
        }
      }
      runOne(m);
      ++runs;
    }
  }
  std::printf("%s: %zu seeds, %zu inputs, no crash\n", argv[0], seeds.size(), runs + seeds.size());
  return 0;
}
