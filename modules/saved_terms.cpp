#include <den/modules/detail/saved_terms.h>

#include <den/util/checks.h>

namespace den {
namespace detail {
namespace {
void put(SavedData& s, const char* key, const torch::Tensor& t) {
  if (t.defined()) s[key] = t;
}
torch::Tensor get(const SavedData& s, const char* key) {
  auto it = s.find(key);
  return it == s.end() ? torch::Tensor() : it->second.toTensor();
}
}  // namespace

void save_terms(SavedData& s, const ObservationTerms& t, const ShadowTables& st) {
  s["n_s"] = t.options.n_s();
  s["n_t"] = t.options.n_t();
  s["shadowing"] = t.options.shadowing();
  s["fresnel"] = t.options.fresnel();
  s["colocated"] = t.options.colocated();
  put(s, "h_index", t.h.index);
  put(s, "h_weight", t.h.weight);
  put(s, "i_index", t.i.index);
  put(s, "i_weight", t.i.weight);
  put(s, "o_index", t.o.index);
  put(s, "o_weight", t.o.weight);
  put(s, "schlick", t.schlick);
  put(s, "inv_cos", t.inv_cos);
  put(s, "cos_h", t.cos_h);
  put(s, "ks", st.ks);
  put(s, "lambda", st.lambda);
}

ObservationTerms load_terms(const SavedData& s) {
  ObservationTerms t;
  t.options.n_s(s.at("n_s").toInt())
      .n_t(s.at("n_t").toInt())
      .shadowing(s.at("shadowing").toBool())
      .fresnel(s.at("fresnel").toBool())
      .colocated(s.at("colocated").toBool());
  t.h = {get(s, "h_index"), get(s, "h_weight")};
  t.i = {get(s, "i_index"), get(s, "i_weight")};
  t.o = {get(s, "o_index"), get(s, "o_weight")};
  t.schlick = get(s, "schlick");
  t.inv_cos = get(s, "inv_cos");
  t.cos_h = get(s, "cos_h");
  return t;
}

ShadowTables load_shadow_tables(const SavedData& s) { return {get(s, "ks"), get(s, "lambda")}; }

}  // namespace detail
}  // namespace den
