#include "metawall/wall/lod_tau.h"

#include <cmath>

namespace metawall::wall {

std::vector<double> levelTausPx(std::span<const double> fractions, std::span<const int> scales,
                                double fovea_tau_px) {
  std::vector<double> taus(fractions.size());
  for (size_t k = 0; k < fractions.size(); ++k) {
    taus[k] = fovea_tau_px / (std::sqrt(fractions[k]) * static_cast<double>(scales[k]));
  }
  return taus;
}

}  // namespace metawall::wall
