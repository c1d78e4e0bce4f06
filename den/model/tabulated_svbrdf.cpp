#include <den/model/tabulated_svbrdf.h>

#include <den/util/checks.h>

namespace den {

TabulatedSvbrdf::TabulatedSvbrdf(torch::Tensor B, torch::Tensor f0, const BrdfOptions& options,
                                 const std::string& who, c10::optional<double> given_f0)
    : B_(std::move(B)), options_(options) {
  check_table_size(options_.n_s(), "n_s");
  check_table_size(options_.n_t(), "n_t");
  TORCH_CHECK(B_.defined() && B_.dim() == 3 && B_.size(0) == options_.n_s() + 1 && B_.size(1) >= 1 &&
                  (B_.size(2) == 1 || B_.size(2) == 3),
              who, " has shape ", shape_string(B_), "; expected [n_s + 1, n_c, C] = [", options_.n_s() + 1,
              ", n_c >= 1, 1 or 3]");
  TORCH_CHECK(B_.scalar_type() == torch::kFloat32 || B_.scalar_type() == torch::kFloat64, who,
              " must be float32 or float64, got ", B_.scalar_type());
  TORCH_CHECK(B_.device().is_cpu(), who, " is on ", B_.device(), "; den's kernels run on the CPU");
  TORCH_CHECK(f0.defined() && (f0.numel() == 1 || (f0.dim() == 1 && f0.size(0) == B_.size(1))), "F0 has shape ",
              shape_string(f0), "; expected [n_c] = [", B_.size(1), "]");
  check_finite(f0, "F0");
  // A layer's F0 buffer is kept as the tensor itself (not a view), so that a load or a change of dtype of the
  // buffer is seen here too.
  f0_ = f0.dim() == 1 && f0.size(0) == B_.size(1) ? f0 : f0.reshape({1}).expand({B_.size(1)}).clone();
  given_f0_ = given_f0.has_value() ? *given_f0 : f0_[0].item<double>();
  refresh();
}

TabulatedSvbrdf::TabulatedSvbrdf(torch::Tensor B, double f0, const BrdfOptions& options, const std::string& who)
    : TabulatedSvbrdf(B, torch::full({B.defined() && B.dim() == 3 ? B.size(1) : 1}, f0, torch::kFloat64), options,
                      who, f0) {}

TabulatedSvbrdf TabulatedSvbrdf::neutral(int64_t n_c, int64_t channels, const BrdfOptions& options, double f0) {
  check_table_size(options.n_s(), "n_s");
  TORCH_CHECK(n_c >= 1, "TabulatedSvbrdf::neutral: n_c must be >= 1, got ", n_c);
  TORCH_CHECK(channels == 1 || channels == 3, "TabulatedSvbrdf::neutral: channels must be 1 or 3, got ", channels);
  auto B = torch::zeros({options.n_s() + 1, n_c, channels});
  B[options.n_s()].fill_(0.5);
  return TabulatedSvbrdf(B, torch::full({n_c}, f0), options, "B", f0);
}

torch::Tensor TabulatedSvbrdf::f0() const { return f0_.to(B_.scalar_type()); }

void TabulatedSvbrdf::refresh() const {
  const auto version = static_cast<int64_t>(B_._version());
  if (version == built_version_ && B_.data_ptr() == built_data_ && B_.scalar_type() == built_dtype_) return;
  check_finite(B_, "B");  // a NaN in B* would spread through every rendered pixel and gradient
  tables_ = make_brdf_tables(options_.n_s(), options_.n_t(), B_.scalar_type());
  if (options_.shadowing()) {
    torch::NoGradGuard no_grad;
    shadow_ = shadow_tables(ndf().detach(), tables_);
  } else {
    shadow_ = {};
  }
  built_version_ = version;
  built_data_ = B_.data_ptr();
  built_dtype_ = B_.scalar_type();
}

const BrdfTables& TabulatedSvbrdf::tables() const {
  refresh();
  return tables_;
}

const ShadowTables& TabulatedSvbrdf::shadow() const {
  refresh();
  return shadow_;
}

TabulatedSvbrdf TabulatedSvbrdf::snapshot(c10::optional<torch::ScalarType> dtype) const {
  const auto type = dtype.value_or(B_.scalar_type());
  return TabulatedSvbrdf(B_.detach().to(type).clone(), f0_.clone(), options_, "B", given_f0_);
}

void TabulatedSvbrdf::check_terms(const ObservationTerms& terms, const std::string& who) const {
  TORCH_CHECK(same_model_terms(terms.options, options_), who, ": the observations were prepared for ",
              describe(terms.options), "; the model is ", describe(options_),
              " (prepare them with the model's options)");
}

}  // namespace den
