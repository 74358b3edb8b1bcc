// The error threshold of each pyramid level for the cluster LOD cut (docs/ARCHITECTURE.md,
// "Cluster LOD"), in the level's own pixels (a level at scale s has pixels s wall pixels wide).
//
// A cut's triangle density on the screen goes as 1 / tau^2 (a triangle of the cut spans about
// tau pixels of error). Level k is meant to draw the share f_k (its LOD fraction: the acuity at
// its inner edge, or the wall file's override) of the fovea's density, so its threshold in wall
// pixels is tau_0 / sqrt(f_k), and in its own pixels tau_0 / (sqrt(f_k) * s_k). A view that puts
// the model flat across the wall then draws the paper's 100/20/10% per level; a level whose
// scale already matches its acuity (s_k^2 = 1 / f_k) draws at the fovea's own tau.
// Pure.
#pragma once

#include <span>
#include <vector>

namespace metawall::wall {

// tau of every level, level k at index k. Preconditions: fractions and scales have the same
// size, every fraction in (0, 1], every scale >= 1, fovea_tau_px > 0.
std::vector<double> levelTausPx(std::span<const double> fractions, std::span<const int> scales,
                                double fovea_tau_px);

}  // namespace metawall::wall
