#pragma once
// Inputs for checking the custom layers: a random batch, and the extremes (grazing and zero cosines, theta_h = 0
// and near 90 degrees, delta-like and all-zero NDFs, k_d = 0, pixel values 0 and 1e4, dim lights, one-hot and
// uniform z, n_c = 1, fully masked points and images, and each model variant). Shared by `den gradcheck` and the
// tests.
#include <den/data/observations.h>

#include <ostream>
#include <string>
#include <vector>

namespace den {

struct LayerCase {
  std::string name;
  Observations obs;
  BrdfOptions brdf;
  torch::Tensor B;   ///< [n_s + 1, n_c, C]
  torch::Tensor z;   ///< [n_p, n_c]
  torch::Tensor f0;  ///< [n_c]
  /// false where finite differences cannot resolve the exact (non-linear through S) forward at any usable step:
  /// an all-zero NDF, whose S is the flat lobe's (shadow_tables) and jumps at D = 0, and 1e4 pixels, whose DM values of 1e12
  /// drown the step in round-off. The Eq. 11 checks still run there (that forward is linear or quadratic).
  bool exact_fd_resolvable = true;
};

/// Printed as its name (GoogleTest finds this by argument-dependent lookup for parameterised tests).
void PrintTo(const LayerCase& c, std::ostream* os);

/// Random, geometrically valid observations (normals within 75 degrees of the view, an orthographic view
/// o = (0, 0, 1), lights within 70 degrees), B* of tabulated Beckmann lobes plus noise, z on the simplex.
LayerCase random_layer_case(int64_t n_p, int64_t m, int64_t n_c, int64_t channels, const BrdfOptions& brdf,
                            torch::ScalarType dtype, uint64_t seed);

/// The extremes listed above, each small (a few points and images, n_s = 16) so that finite differences over
/// every entry of B* stay quick.
std::vector<LayerCase> extreme_layer_cases(torch::ScalarType dtype, uint64_t seed);

}  // namespace den
