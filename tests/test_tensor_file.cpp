// The tensor-file reader (den/io/tensor_file.h) and the checks of RglMaterial::load and eval
// (den/brdf/rgl_material.h): every dtype, truncated and corrupt files, missing and misshapen fields, bad
// arguments. Tests on a real file skip without ../shared/data/rgl.
#include <gtest/gtest.h>

#include <den/brdf/rgl_material.h>
#include <den/io/tensor_file.h>

#include "rgl_test_support.h"
#include "test_support.h"

#include <string>
#include <vector>

using namespace den::test;

// ---------------------------------------------------------------------------------------------------------
// The tensor-file reader.

TEST(TensorFile, ReadsTheFieldsOfARealFile) {
  REQUIRE_RGL();
  const auto fields = den::read_tensor_file(rgl_file("paper_white"));
  for (const char* name : {"ndf", "sigma", "vndf", "luminance", "rgb", "theta_i", "phi_i", "description"})
    EXPECT_EQ(fields.count(name), 1u) << name;
  EXPECT_EQ(fields.at("ndf").sizes(), (std::vector<int64_t>{2, 128}));
  EXPECT_EQ(fields.at("vndf").sizes(), (std::vector<int64_t>{1, 8, 128, 128}));
  EXPECT_EQ(fields.at("rgb").sizes(), (std::vector<int64_t>{1, 8, 3, 32, 32}));
  EXPECT_EQ(fields.at("ndf").scalar_type(), torch::kFloat64);
  EXPECT_EQ(fields.at("description").scalar_type(), torch::kUInt8);
  EXPECT_EQ(fields.at("version").scalar_type(), torch::kInt64);  // uint32 widened
  EXPECT_NEAR(fields.at("theta_i")[7].item<double>(), kPi / 2, 1e-6);
}

TEST(TensorFile, DecodesEveryDtype) {
  den::test::TempDir dir("tensor_file");
  std::vector<OutField> fields;
  // One element each: 1 uint8, 2 int8, 3 uint16, 4 int16, 5 uint32, 6 int32, 7 uint64, 8 int64, 9 float16,
  // 10 float32, 11 float64.
  auto raw = [](auto v) {
    std::vector<uint8_t> b;
    put(b, v);
    return b;
  };
  fields.push_back({"u8", 1, {1}, raw(uint8_t{200})});
  fields.push_back({"i8", 2, {1}, raw(int8_t{-5})});
  fields.push_back({"u16", 3, {1}, raw(uint16_t{60000})});
  fields.push_back({"i16", 4, {1}, raw(int16_t{-300})});
  fields.push_back({"u32", 5, {1}, raw(uint32_t{4000000000u})});
  fields.push_back({"i32", 6, {1}, raw(int32_t{-70000})});
  fields.push_back({"u64", 7, {1}, raw(uint64_t{1} << 40)});
  fields.push_back({"i64", 8, {1}, raw(int64_t{-(int64_t{1} << 40)})});
  fields.push_back({"f16", 9, {1}, raw(uint16_t{0x3e00})});  // 1.5
  fields.push_back({"f32", 10, {1}, raw(0.25f)});
  fields.push_back({"f64", 11, {2, 1}, [] {
                      std::vector<uint8_t> b;
                      put(b, -2.5);
                      put(b, 1e300);
                      return b;
                    }()});
  const auto path = dir.file("all.bsdf");
  write_bytes(path, encode_tensor_file(fields));
  const auto t = den::read_tensor_file(path);
  EXPECT_EQ(t.at("u8").item<uint8_t>(), 200);
  EXPECT_EQ(t.at("i8").item<int64_t>(), -5);
  EXPECT_EQ(t.at("u16").item<int64_t>(), 60000);
  EXPECT_EQ(t.at("i16").item<int64_t>(), -300);
  EXPECT_EQ(t.at("u32").item<int64_t>(), 4000000000LL);
  EXPECT_EQ(t.at("i32").item<int64_t>(), -70000);
  EXPECT_EQ(t.at("u64").item<int64_t>(), int64_t{1} << 40);
  EXPECT_EQ(t.at("i64").item<int64_t>(), -(int64_t{1} << 40));
  EXPECT_EQ(t.at("f16").item<double>(), 1.5);
  EXPECT_EQ(t.at("f32").item<double>(), 0.25);
  EXPECT_EQ(t.at("f64").sizes(), (std::vector<int64_t>{2, 1}));
  EXPECT_EQ(t.at("f64")[1][0].item<double>(), 1e300);
}

TEST(TensorFile, RejectsBadInputNamingThePath) {
  REQUIRE_RGL();
  den::test::TempDir dir("tensor_file");
  const auto real = read_bytes(rgl_file("paper_white"));
  ASSERT_GT(real.size(), 1000u);
  // Truncated: inside the magic, the version, the field count, a field header, and the data.
  for (size_t n : {size_t{0}, size_t{5}, size_t{13}, size_t{17}, size_t{18}, size_t{40}, size_t{300}, size_t{411},
                   size_t{1000}, real.size() / 2, real.size() - 1}) {
    const auto path = dir.file("cut_" + std::to_string(n) + ".bsdf");
    write_bytes(path, std::vector<uint8_t>(real.begin(), real.begin() + static_cast<std::ptrdiff_t>(n)));
    SCOPED_TRACE("first " + std::to_string(n) + " bytes");
    expect_error([&] { den::read_tensor_file(path); }, {path});
    expect_error([&] { den::RglMaterial::load(path); }, {path});
  }
  auto patched = [&](const std::string& name, size_t at, std::vector<uint8_t> bytes) {
    auto b = real;
    std::copy(bytes.begin(), bytes.end(), b.begin() + static_cast<std::ptrdiff_t>(at));
    const auto path = dir.file(name);
    write_bytes(path, b);
    return path;
  };
  const auto bad_magic = patched("magic.bsdf", 0, {'x'});
  expect_error([&] { den::read_tensor_file(bad_magic); }, {bad_magic, "magic"});
  const auto bad_major = patched("major.bsdf", 12, {2});
  expect_error([&] { den::read_tensor_file(bad_major); }, {bad_major, "version 2.0"});
  const auto bad_minor = patched("minor.bsdf", 13, {1});
  expect_error([&] { den::read_tensor_file(bad_minor); }, {bad_minor, "version 1.1"});
  // The first field is "version" (name length 7): its dtype byte at 18 + 2 + 7 + 2, its offset after it.
  ASSERT_EQ(std::string(real.begin() + 20, real.begin() + 27), "version");
  const auto bad_dtype = patched("dtype.bsdf", 29, {12});
  expect_error([&] { den::read_tensor_file(bad_dtype); }, {bad_dtype, "'version'", "dtype"});
  const auto zero_dtype = patched("dtype0.bsdf", 29, {0});
  expect_error([&] { den::read_tensor_file(zero_dtype); }, {zero_dtype, "dtype"});
  const auto bad_offset = patched("offset.bsdf", 30, {0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x7f});
  expect_error([&] { den::read_tensor_file(bad_offset); }, {bad_offset, "'version'", "offset"});
  const auto bad_count = patched("count.bsdf", 14, {0xff, 0xff, 0xff, 0x0f});
  expect_error([&] { den::read_tensor_file(bad_count); }, {bad_count, "truncated"});
  const auto missing = dir.file("absent.bsdf");
  expect_error([&] { den::read_tensor_file(missing); }, {missing});
  expect_error([&] { den::RglMaterial::load(missing); }, {missing});
  expect_error([&] { den::read_tensor_file(dir.path.string()); }, {dir.path.string()});  // a directory
}

// Every single-byte corruption of the header must either parse or throw c10::Error, never crash.
TEST(TensorFile, SurvivesCorruptHeaderBytes) {
  REQUIRE_RGL();
  den::test::TempDir dir("tensor_file");
  const auto real = read_bytes(rgl_file("cc_ibiza_sunset"));
  const auto path = dir.file("corrupt.bsdf");
  int thrown = 0;
  for (size_t at = 0; at < 412; ++at) {
    for (uint8_t value : {uint8_t{0x00}, uint8_t{0xff}}) {
      auto b = real;
      b[at] = value;
      write_bytes(path, b);
      try {
        den::RglMaterial::load(path);
      } catch (const c10::Error& e) {
        ++thrown;
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
      }
    }
  }
  EXPECT_GT(thrown, 100);
}

TEST(RglMaterial, LoadRejectsMissingAndMisshapenFields) {
  den::test::TempDir dir("rgl");
  const auto theta = torch::linspace(0, kPi / 2, 3, torch::kFloat64);
  auto good = [&] {
    return std::vector<OutField>{float_field("theta_i", theta),
                                 float_field("phi_i", torch::zeros({1})),
                                 float_field("ndf", torch::ones({2, 4})),
                                 float_field("sigma", torch::ones({2, 4})),
                                 float_field("vndf", torch::ones({1, 3, 4, 4})),
                                 float_field("luminance", torch::ones({1, 3, 2, 2})),
                                 float_field("rgb", torch::full({1, 3, 3, 2, 2}, 0.5)),
                                 OutField{"description", 1, {2}, {'o', 'k'}},
                                 OutField{"jacobian", 1, {1}, {1}}};
  };
  // The minimal good file loads: constant tables, so f cos(theta_o) = 0.5 * 1 / (4 * 1).
  const auto ok = dir.file("ok.bsdf");
  write_bytes(ok, encode_tensor_file(good()));
  const auto m = den::RglMaterial::load(ok);
  EXPECT_EQ(m.description(), "ok");
  EXPECT_EQ(m.name(), "ok");
  const auto w = torch::tensor({{0.0, 0.6, 0.8}}, torch::kFloat64);
  EXPECT_NEAR(m.eval(w, w)[0][1].item<double>(), 0.125 / 0.8, 1e-12);

  struct Case {
    std::string field;
    OutField replacement;  // empty name: drop the field
    std::string expect;
  };
  const std::vector<Case> cases = {
      {"rgb", {"", 0, {}, {}}, "'rgb' is missing"},
      {"vndf", {"", 0, {}, {}}, "'vndf' is missing"},
      {"jacobian", {"", 0, {}, {}}, "'jacobian' is missing"},
      {"rgb", float_field("rgb", torch::ones({1, 3, 4, 2, 2})), "'rgb' has shape"},
      {"vndf", float_field("vndf", torch::ones({1, 2, 4, 4})), "'vndf' has shape"},
      {"ndf", float_field("ndf", torch::ones({4})), "'ndf' has shape"},
      {"sigma", float_field("sigma", torch::zeros({2, 4})), "'sigma' must be positive"},
      {"vndf", float_field("vndf", torch::zeros({1, 3, 4, 4})), "'vndf' has a (phi_i, theta_i) slice"},
      {"theta_i", float_field("theta_i", theta.flip(0)), "'theta_i' must be strictly increasing"},
      {"phi_i", float_field("phi_i", torch::linspace(0, kPi, 4)), "anisotropic"},
      {"ndf", float_field("ndf", torch::full({2, 4}, std::nan(""))), "'ndf' holds NaN"},
      {"description", float_field("description", torch::ones({2})), "'description' must be uint8"},
  };
  for (const auto& c : cases) {
    auto fields = good();
    for (auto& f : fields)
      if (f.name == c.field) f = c.replacement;
    fields.erase(std::remove_if(fields.begin(), fields.end(), [](const OutField& f) { return f.name.empty(); }),
                 fields.end());
    const auto path = dir.file(c.field + "_" + std::to_string(&c - cases.data()) + ".bsdf");
    write_bytes(path, encode_tensor_file(fields));
    SCOPED_TRACE(c.expect);
    expect_error([&] { den::RglMaterial::load(path); }, {path, c.expect});
  }
}

TEST(RglMaterial, EvalChecksItsInput) {
  REQUIRE_RGL();
  const auto m = den::RglMaterial::load(rgl_file("paper_white"));
  const auto w = hemisphere(4, 1);
  expect_error([&] { m.eval(w.slice(1, 0, 2), w); }, {"wi", "[k, 3]"});
  expect_error([&] { m.eval(w, w.slice(0, 0, 3)); }, {"wo", "[k, 3]"});
  expect_error([&] { m.eval(w.to(torch::kFloat32), w); }, {"float64"});
  expect_error([&] { m.eval(w * 2, w); }, {"wi", "unit"});
  expect_error([&] { m.eval(w, w.clone().fill_(std::nan(""))); }, {"wo", "NaN"});
  expect_error([&] { m.ndf(torch::zeros({2, 2}, torch::kFloat64)); }, {"theta_h", "[k]"});
  expect_error([&] { den::RglMaterial().eval(w, w); }, {"not loaded"});
  EXPECT_EQ(m.eval(torch::zeros({0, 3}, torch::kFloat64), torch::zeros({0, 3}, torch::kFloat64)).size(0), 0);
  // Below (and on) the horizon: zero.
  auto below = w.clone();
  below.select(1, 2).neg_();
  EXPECT_EQ(m.eval(below, w).abs().max().item<double>(), 0.0);
  EXPECT_EQ(m.eval(w, below).abs().max().item<double>(), 0.0);
  EXPECT_GT(m.eval(w, w).min().item<double>(), 0.0);
}
