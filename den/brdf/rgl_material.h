#pragma once
// Measured isotropic RGB BRDFs of the RGL database (Dupuy & Jakob 2018, "An Adaptive Parameterization for
// Efficient Material Acquisition and Rendering"; the tensor files Mitsuba's `measured` plugin reads), evaluated
// as measured: the stored RGB samples, interpolated in the paper's VNDF-warped parameterisation, times the
// measured NDF over 4 sigma(i) (Mitsuba 3, src/bsdfs/measured.cpp). No analytic fit in between.
#include <torch/torch.h>

#include <memory>
#include <string>

namespace den {

class RglMaterial {
 public:
  /// Read and check a `.bsdf` tensor file (den/io/tensor_file.h): the fields ndf, sigma, vndf, luminance, rgb,
  /// theta_i, phi_i, description and their shapes. Throws c10::Error naming the file and field.
  static RglMaterial load(const std::string& path);

  /// f_r(i, o) in RGB (1/sr, not times the cosine): wi, wo [k, 3] float64 unit vectors in the local frame
  /// (n = +z). Zero where either is below the horizon. Returns [k, 3] float64. Thread-safe; parallel over k.
  /// Mitsuba's eval returns f_r cos(theta_o) (the stored rgb times D / (4 sigma(i))); this divides the cosine
  /// out, so near the horizon f_r grows as 1 / cos(theta_o) wherever the measured f_r cos(theta_o) does not
  /// vanish. The measured rgb is used as stored: a few samples are slightly negative (noise).
  /// The data are conditioned on wi (Mitsuba's si.wi, the direction towards the viewer in a renderer, the
  /// gonioreflectometer's tabulated incidence): call eval(camera, light) for f_r, as den synth does, so the
  /// 1 / cos division applies to the light's cosine, which the renderer multiplies back in (bounded product).
  torch::Tensor eval(const torch::Tensor& wi, const torch::Tensor& wo) const;

  /// The measured microfacet distribution D(theta_h) (1/sr, normalised as in the file: the integral of
  /// D(h) (h.n) dw_h over the hemisphere is ~1), interpolated linearly in u = sqrt(theta_h / (pi/2)) as the
  /// file's table is. theta_h [k] float64 radians -> [k] float64.
  torch::Tensor ndf(const torch::Tensor& theta_h) const;

  /// The stored NDF table [n_phi, n_theta] float64 over u_k = k / (n_theta - 1) (isotropic: n_phi rows repeat).
  const torch::Tensor& ndf_table() const { return ndf_table_; }
  const std::string& name() const { return name_; }          ///< file stem, e.g. "paper_white_rgb"
  const std::string& description() const { return description_; }
  const std::string& source() const { return source_; }

 private:
  struct Data;
  std::shared_ptr<const Data> data_;
  torch::Tensor ndf_table_;
  std::string name_, description_, source_;
};

}  // namespace den
