// den export: a saved fit as a .glb that den reads back as the fit itself (den eval reproduces every metric) and
// that the Khronos glTF Validator accepts; what cannot be exported is refused with nothing written.
#include "test_support.h"
#include "viewer_test_support.h"

#include <den/export/gltf_writer.h>
#include <den/train/app/export.h>
#include <den/train/app/relight.h>
#include <den/train/app/run.h>

#include <filesystem>

namespace {

namespace fs = std::filesystem;

/// A short fit of the built-in capture (IO's alternations are slow: 3 are enough for a tabulated model to export).
nlohmann::json fit(const den::test::TempDir& dir, const std::string& method) {
  return den::run_fit(den::RunOptions()
                          .method(den::parse_method(method))
                          .out(dir.file(method))
                          .trainer(den::TrainerOptions().epochs(method == "io" ? 3 : 20).seconds(0))
                          .progress(false));
}

TEST(Export, EvalOfTheGlbReproducesTheFitsMetrics) {
  den::test::TempDir dir;
  fit(dir, "den");
  const auto summary = den::run_export(den::ExportOptions().model(dir.file("den")).gltf(dir.file("den.glb")));
  EXPECT_EQ(summary.at("kind"), "normal_map");
  ASSERT_EQ(summary.at("bases").size(), 3u);
  for (const auto& b : summary.at("bases")) {
    EXPECT_GT(b.at("roughness").get<double>(), 0.0);
    // The GGX lobe viewers get stands in for den's table: close for the built-in (GGX) materials, never exact.
    EXPECT_GT(b.at("ggx_relative_error").get<double>(), 0.0);
    EXPECT_LT(b.at("ggx_relative_error").get<double>(), 0.5);
  }
  const auto from_folder = den::run_eval(dir.file("den"), "");
  const auto from_glb = den::run_eval(dir.file("den.glb"), "");
  // The acceptance bound is 1e-6 dB; the tables and weights are stored bit for bit, so they agree exactly.
  EXPECT_NEAR(from_glb.at("psnr_db").get<double>(), from_folder.at("psnr_db").get<double>(), 1e-6);
  EXPECT_NEAR(from_glb.at("psnr_test_db").get<double>(), from_folder.at("psnr_test_db").get<double>(), 1e-6);
  EXPECT_EQ(from_glb.at("per_image"), from_folder.at("per_image"));
  // den relight reads the export as it reads the folder.
  const auto a = den::run_relight(den::RelightOptions().model(dir.file("den")).out(dir.file("a")).held_out(true));
  const auto b = den::run_relight(den::RelightOptions().model(dir.file("den.glb")).out(dir.file("b")).held_out(true));
  EXPECT_EQ(a.at("psnr_db"), b.at("psnr_db"));
  // The file carries den's tables exactly.
  const auto asset = den::read_den_glb(dir.file("den.glb"));
  EXPECT_EQ(asset.den.at("format"), "den-svbrdf");
  EXPECT_EQ(asset.den_tensors.at("weight_texture").sizes(), (std::vector<int64_t>{48, 48, 3}));
  EXPECT_EQ(asset.den_tensors.at("state.B").dim(), 3);
}

TEST(Export, KhronosValidatorReportsNoErrors) {
  const auto missing = missing_tools(false);
  if (!missing.empty()) GTEST_SKIP() << missing;
  den::test::TempDir dir;
  fit(dir, "io");
  den::run_export(den::ExportOptions().model(dir.file("io")).gltf(dir.file("io.glb")));
  int status = -1;
  const auto report = validate_glb(dir.file("io.glb"), &status);
  EXPECT_EQ(status, 0);
  ASSERT_TRUE(report.is_object());
  EXPECT_EQ(report.at("numErrors"), 0);
}

TEST(Export, FitsWithoutTablesAndUnwritableFilesAreRefusedWithNothingWritten) {
  den::test::TempDir dir;
  fit(dir, "dsc");
  den::test::expect_error_with([&] { den::run_export(den::ExportOptions().model(dir.file("dsc")).gltf(dir.file("dsc.glb"))); },
                               {"tabulated", "dsc"});
  EXPECT_FALSE(fs::exists(dir.file("dsc.glb")));
  fit(dir, "den");
  den::test::expect_error_with(
      [&] { den::run_export(den::ExportOptions().model(dir.file("den")).gltf(dir.file("no/such/folder/x.glb"))); },
      {"no/such/folder/x.glb"});
  den::test::expect_error_with([&] { den::run_export(den::ExportOptions().model(dir.file("absent")).gltf(dir.file("x.glb"))); },
                               {"absent"});
  EXPECT_FALSE(fs::exists(dir.file("x.glb")));
  // A .glb that is not a den export is refused by den eval, naming it.
  den::test::write_text(dir.file("other.glb"), "glTF not really");
  den::test::expect_error_with([&] { den::run_eval(dir.file("other.glb"), ""); }, {"other.glb"});
}

}  // namespace
