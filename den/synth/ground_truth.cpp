#include <den/synth/ground_truth.h>
#include <den/util/tensor_options.h>
#include <den/util/tensor_options.h>

#include <den/io/exr.h>
#include <den/io/files.h>
#include <den/io/png.h>

#include <cmath>
#include <filesystem>
#include <fstream>

namespace den {
namespace {

// Cells of the NDF normalisation's midpoint rule in u: the quadrature error is below 1e-6 for GGX alpha >= 0.01
// and for the RGL tables (linear in u between 128 samples).
constexpr int64_t kIntegralCells = 4096;


}  // namespace

torch::Tensor ground_truth_ndf_angles() {
  auto u = torch::arange(kGroundTruthNdfSamples, kF64) / static_cast<double>(kGroundTruthNdfSamples - 1);
  return 0.5 * M_PI * u * u;
}

double ndf_hemisphere_integral(const SynthMaterial& material) {
  // theta = (pi/2) u^2, d theta = pi u du; dw = sin(theta) d theta d phi, integrated over phi: 2 pi.
  auto u = (torch::arange(kIntegralCells, kF64) + 0.5) / static_cast<double>(kIntegralCells);
  auto theta = 0.5 * M_PI * u * u;
  auto integrand = material.ndf(theta) * torch::cos(theta) * torch::sin(theta) * (2.0 * M_PI) * (M_PI * u);
  return integrand.sum().item<double>() / static_cast<double>(kIntegralCells);
}

nlohmann::json material_ground_truth(const SynthMaterial& material) {
  auto theta = ground_truth_ndf_angles();
  const double integral = ndf_hemisphere_integral(material);
  TORCH_CHECK(integral > 0.0 && std::isfinite(integral), "den synth: material '", material.spec(),
              "' has an NDF whose hemispherical integral is ", integral, " (expected > 0)");
  nlohmann::json j = {{"name", material.name()},
                      {"spec", material.spec()},
                      {"kind", material.kind_name()},
                      {"ndf", {{"theta_h", to_vector(theta)}, {"D", to_vector(material.ndf(theta) / integral)}}},
                      {"ndf_integral", integral}};
  if (material.kind() == SynthMaterial::Kind::Analytic) {
    const auto& l = material.lobe();
    j["params"] = {{"model", "lambert + ggx, smith height-correlated G2, schlick fresnel"},
                   {"alpha", l.alpha},
                   {"kd", l.k_d},
                   {"ks", l.k_s},
                   {"f0", l.f0}};
  } else {
    j["file"] = std::filesystem::absolute(material.spec()).lexically_normal().string();
    j["description"] = material.rgl().description();
  }
  return j;
}

void write_json_file(const std::string& path, const nlohmann::json& value) {
  write_file_atomically(path, value.dump(2) + "\n");
}

std::string write_ground_truth(const std::string& folder, const std::vector<SynthMaterial>& materials,
                               const MaterialTexture& texture, const TextureAtlas& atlas,
                               const nlohmann::json& extra) {
  namespace fs = std::filesystem;
  const fs::path root(folder);
  fs::create_directories(root / "ground_truth");
  const std::string map_rel = "ground_truth/material_weights.exr", coverage_rel = "ground_truth/coverage.png";
  std::vector<std::string> channels;
  for (int64_t k = 0; k < texture.n_materials(); ++k) channels.push_back("m" + std::to_string(k));
  write_exr((root / map_rel).string(), texture.texel_weights(), channels);
  const int64_t s = atlas.size;
  auto coverage = torch::zeros({s * s}, torch::kFloat32);
  coverage.index_fill_(0, atlas.texel.to(torch::kInt64), 1.0);
  write_png((root / coverage_rel).string(), coverage.reshape({s, s, 1}));

  nlohmann::json j = {{"format", "den-ground-truth"},
                      {"version", 1},
                      {"texture_size", s},
                      {"material_map", map_rel},
                      {"material_channels", channels},
                      {"coverage_map", coverage_rel}};
  nlohmann::json list = nlohmann::json::array();
  for (const auto& m : materials) list.push_back(material_ground_truth(m));
  j["materials"] = list;
  for (const auto& [key, value] : extra.items()) j[key] = value;
  write_json_file((root / "ground_truth.json").string(), j);
  return "ground_truth.json";
}

}  // namespace den
