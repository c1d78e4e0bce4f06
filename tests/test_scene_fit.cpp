// The 3D round trip at test scale: den synth renders Suzanne with three materials (one RGL measured) from a
// sphere of co-located flash views, den fit gathers it in texture space and fits it, and the result is held
// against the ground truth. The full-scale figures (512^2 texture, 64 views, 100 s) are in docs/results.md; the
// bounds here are what this smaller capture reaches, with a margin (measured: see each assertion).
#include "test_support.h"
#include "viewer_test_support.h"

#include <den/export/ggx_fit.h>
#include <den/export/gltf_writer.h>
#include <den/io/display.h>
#include <den/render/mesh_render.h>
#include <den/scene/texture_map.h>
#include <den/train/app/export.h>

#include <den/synth/synth.h>
#include <den/train/app/relight.h>
#include <den/train/app/run.h>

#include <filesystem>

namespace {

const std::string kShared = DEN_SHARED_DIR;

std::string suzanne() { return kShared + "/data/gltf/Suzanne/Suzanne.gltf"; }
std::string paper_white() { return kShared + "/data/rgl/paper_white_rgb.bsdf"; }

#define SKIP_WITHOUT_SHARED_DATA()                                                                       \
  if (!std::filesystem::exists(suzanne()) || !std::filesystem::exists(paper_white()))                    \
  GTEST_SKIP() << "shared data not found (" << suzanne() << ", " << paper_white()                         \
               << "): the 3D round trip needs a glTF mesh and an RGL material"

nlohmann::json synth_and_fit(const den::test::TempDir& dir, den::RigLights lights, bool visibility) {
  den::synthesise(den::SynthOptions()
                      .mesh(suzanne())
                      .materials({paper_white(), "red-plastic", "gold-metal"})
                      .views(40)
                      .lights(lights)
                      .image_size(192)
                      .texture_size(96)
                      // 1.7 texels at this size (Suzanne's 96^2 texels are 0.03 radii); at 0.15 (5 texels) a
                      // third of the texels are blends and the point-light fit's dominant bases split them
                      // differently from seed to seed (material_accuracy 0.58 to 0.86 measured)
                      .border_width(0.05)
                      .out(dir.file("capture")));
  auto j = den::run_fit(den::RunOptions()
                          .data(dir.file("capture/scene.json"))
                          .texture_size(96)
                          .visibility(visibility)
                          .out(dir.file("fit"))
                          .trainer(den::TrainerOptions().epochs(150).seconds(0))
                          .progress(false));
  std::cout << "round trip: psnr " << j.at("psnr_db") << " dB, held out " << j.at("psnr_test_db")
            << " dB, material_accuracy " << j.at("material_accuracy") << ", ndf_rel_err " << j.at("ndf_rel_err")
            << ", true materials " << j.at("ground_truth_render").at("psnr_db") << " dB, " << j.at("n_points")
            << " texels, " << j.at("seconds") << " s\n";
  return j;
}

// den export of the fit: den eval reads the .glb back to the same metrics, the Khronos validator accepts it, and
// the viewer page in headless Chromium shows it where den's camera rays see the mesh, in the colours of its base
// colour texture.
void check_export(const den::test::TempDir& dir) {
  const auto glb = dir.file("suzanne.glb");
  const auto summary = den::run_export(den::ExportOptions().model(dir.file("fit")).gltf(glb));
  std::cout << "export: " << summary.at("bases").dump() << "\n";
  const auto folder = den::run_eval(dir.file("fit"), ""), exported = den::run_eval(glb, "");
  EXPECT_NEAR(exported.at("psnr_db").get<double>(), folder.at("psnr_db").get<double>(), 1e-6);
  EXPECT_NEAR(exported.at("psnr_test_db").get<double>(), folder.at("psnr_test_db").get<double>(), 1e-6);
  const auto missing = missing_tools(true);
  // The fit's own checks above have run; without the tools the validator and viewer checks cannot, and the test
  // says so as a skip rather than passing without them.
  if (!missing.empty()) GTEST_SKIP() << "the validator and viewer checks cannot run: " << missing;
  int status = -1;
  const auto report = validate_glb(glb, &status);
  EXPECT_EQ(status, 0);
  EXPECT_EQ(report.value("numErrors", -1), 0);
  // View 0 of the capture, seen by the viewer (unlit: the base colour texture alone) and by den's camera rays.
  const auto scene = den::read_scene(dir.file("capture/scene.json"));
  const auto& cam = scene.images[0].camera;
  den::test::write_text(dir.file("camera.json"),
                        nlohmann::json({{"width", cam.width}, {"height", cam.height}, {"fx", cam.fx}, {"fy", cam.fy},
                                        {"cx", cam.cx}, {"cy", cam.cy}, {"camera_to_world", cam.camera_to_world}})
                            .dump());
  const auto shot = screenshot(glb, dir.file("camera.json"), dir.file("shot.png"), "unlit");
  if (!shot.rgb.defined()) return;
  const auto mesh = den::load_gltf(suzanne());
  const den::RayScene rays(mesh);
  den::MeshSurface surface;
  surface.mesh = &mesh;
  surface.rays = &rays;
  surface.brdf = [](const torch::Tensor& uv, const torch::Tensor&, const torch::Tensor&, const torch::Tensor&,
                    const torch::Tensor&) { return torch::zeros({uv.size(0), 3}, torch::kFloat64); };
  const auto px = den::pixel_surface(surface, cam);
  const double overlap = iou(shot.mask, px.front);
  // The base colour texture as the file holds it, sampled at den's hits (bilinear, REPEAT), in sRGB.
  const auto asset = den::read_den_glb(glb);
  const auto& state = asset.den_tensors;
  const bool fresnel = state.at("state.fresnel").item<double>() != 0;
  const auto& B = state.at("state.B");
  const auto bases = den::basis_materials(B, fresnel ? state.at("state.f0") : torch::ones({B.size(1)}, torch::kFloat64));
  const auto tex = den::material_textures(bases, state.at("weight_texture")).base_color;
  const int64_t S = tex.size(0);
  const den::TextureMap base(S, torch::arange(S * S, torch::kInt64), tex.reshape({S * S, 3}), 0);
  const auto both = shot.mask & px.front;
  const auto expected = den::linear_to_srgb(base.sample(px.uv.reshape({-1, 2}))).reshape({cam.height, cam.width, 3});
  const auto mean_shot = shot.rgb.to(torch::kFloat64).index({both}).mean(0);
  const auto mean_den = expected.index({both}).mean(0);
  const double colour_error = (mean_shot - mean_den).abs().max().item<double>();
  auto rgb = [](const torch::Tensor& t) {
    return "(" + std::to_string(t[0].item<double>()) + ", " + std::to_string(t[1].item<double>()) + ", " +
           std::to_string(t[2].item<double>()) + ")";
  };
  std::cout << "viewer: IoU " << overlap << ", mean colour " << rgb(mean_shot) << " against the texture's "
            << rgb(mean_den) << " (max " << colour_error * 255 << "/255), " << shot.seconds << " s\n";
  // Measured (chromium 156, three 0.187.0): IoU 0.9991, colour within 0.15/255.
  EXPECT_GE(overlap, 0.95);
  EXPECT_LE(colour_error, 3.0 / 255);
}

TEST(SceneFit, ColocatedSuzanneRecoversItsMaterials) {
  SKIP_WITHOUT_SHARED_DATA();
  den::test::TempDir dir;
  const auto j = synth_and_fit(dir, den::RigLights::Colocated, true);
  EXPECT_EQ(j.at("n_c"), 3);  // the capture's known number of materials
  EXPECT_FALSE(j.at("fresnel").get<bool>());  // co-located: the reduced model folds F0 into the NDF
  EXPECT_EQ(j.at("capture").at("shadow_rays").get<int64_t>(), 0);  // the flash lights what the camera sees
  EXPECT_TRUE(j.at("capture").at("under_observed_texels").get<int64_t>() < j.at("capture").at("covered_texels").get<int64_t>() / 4);
  // Measured: 39.7 dB training, 43.3 dB held out, material_accuracy 0.967, ndf_rel_err 0.61; the
  // true materials reproduce the gathered observations to 38.1 dB (a fit can pass them: it absorbs part of the
  // gathering error into its weights).
  EXPECT_GE(j.at("psnr_db").get<double>(), 38.0);
  EXPECT_GE(j.at("psnr_test_db").get<double>(), 38.0);
  EXPECT_GE(j.at("ground_truth_render").at("psnr_db").get<double>(), 37.0);
  EXPECT_GE(j.at("material_accuracy").get<double>(), 0.9);
  EXPECT_LE(j.at("ndf_rel_err").get<double>(), 1.0);
  check_export(dir);
}

TEST(SceneFit, PointLightsOffTheCameraUseTheGeneralModelAndShadowRays) {
  SKIP_WITHOUT_SHARED_DATA();
  den::test::TempDir dir;
  const auto j = synth_and_fit(dir, den::RigLights::Point, true);
  EXPECT_GT(j.at("capture").at("shadow_rays").get<int64_t>(), 0);
  // Measured: 39.6 dB training, 45.6 dB held out, material_accuracy 0.930, ndf_rel_err 0.82; the
  // true materials reproduce the gathered observations to 41.1 dB.
  EXPECT_TRUE(j.at("fresnel").get<bool>());  // the general model: point lights off the camera show Fresnel
  EXPECT_GE(j.at("psnr_db").get<double>(), 38.0);
  EXPECT_GE(j.at("psnr_test_db").get<double>(), 38.0);
  EXPECT_GE(j.at("ground_truth_render").at("psnr_db").get<double>(), 40.0);
  EXPECT_GE(j.at("material_accuracy").get<double>(), 0.9);
  EXPECT_LE(j.at("ndf_rel_err").get<double>(), 1.0);

  // den relight renders the fit from each held-out camera under its light (image space, Embree shadow rays) and
  // holds it against den synth's photograph of that view.
  const auto r = den::run_relight(den::RelightOptions().model(dir.file("fit")).out(dir.file("relit")).held_out(true));
  ASSERT_EQ(r.at("images").size(), j.at("n_test_images").get<size_t>());
  std::cout << "relit held-out views: " << r.at("psnr_db") << " dB (den fit: " << j.at("psnr_test_db") << " dB)\n";
  for (const auto& im : r.at("images"))
    std::cout << "  " << im.at("name") << ": " << im.at("psnr_db") << " dB, on the surface den fit scored "
              << im.at("psnr_observed_db") << " dB; den fit " << im.at("fit_psnr_db") << " dB\n";
  // Measured: 40.7 dB pooled against den fit's 45.6 dB. At this scale each of the 5118 texels spans several
  // pixels of the 192^2 views, so a texel's fitting error covers more of the image than of den fit's score (at
  // full scale, 512^2 texels and 64 views, the gap is far smaller: docs/results.md).
  EXPECT_GE(r.at("psnr_db").get<double>(), 38.0);
}

}  // namespace
