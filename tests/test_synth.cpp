// osop synth: BOP-format scenes whose files agree with each other (masks, counts, boxes,
// depth) and with the poses they record; bad inputs.
#include <Eigen/Geometry>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "io/bop.hpp"
#include "io/image.hpp"
#include "geometry/camera.hpp"
#include "render/synth.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

namespace fs = std::filesystem;

void write_box(const fs::path& p, float sx, float sy, float sz) {
  std::ofstream f(p);
  f << "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\n"
       "property uchar red\nproperty uchar green\nproperty uchar blue\nelement face 12\n"
       "property list uchar int vertex_indices\nend_header\n";
  for (int i = 0; i < 8; ++i)
    f << (i & 1 ? sx : -sx) << " " << (i & 2 ? sy : -sy) << " " << (i & 4 ? sz : -sz) << " 200 " << 40 * i << " 90\n";
  const int q[6][4] = {{0, 1, 3, 2}, {4, 6, 7, 5}, {0, 4, 5, 1}, {2, 3, 7, 6}, {0, 2, 6, 4}, {1, 5, 7, 3}};
  for (const auto& a : q) f << "3 " << a[0] << " " << a[1] << " " << a[2] << "\n3 " << a[0] << " " << a[2] << " " << a[3] << "\n";
}

class SynthTest : public VkTest {
 protected:
  // One folder per test and process: ctest runs tests in parallel.
  fs::path dir_ = fs::temp_directory_path() /
                 ("osop_test_synth_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "_" +
                  std::to_string(::getpid()));
  void TearDown() override {
    fs::remove_all(dir_);
    VkTest::TearDown();
  }
};

TEST_F(SynthTest, WritesConsistentBopScenes) {
  fs::create_directories(dir_ / "models");
  write_box(dir_ / "models/obj_000003.ply", 40, 30, 20);
  write_box(dir_ / "models/obj_000007.ply", 25, 60, 35);
  SynthOptions o;
  o.models_dir = (dir_ / "models").string();
  o.out_dir = (dir_ / "out").string();
  o.images = 3, o.objects = 4, o.width = 160, o.height = 120, o.seed = 7;
  const SynthStats st = synthesize(ctx(), sched(), o);
  EXPECT_EQ(st.images, 3);
  EXPECT_EQ(st.instances, 12);
  const fs::path scene = dir_ / "out/test/000000";
  auto load = [](const fs::path& p) { return nlohmann::json::parse(std::ifstream(p)); };
  const auto gt = load(scene / "scene_gt.json"), info = load(scene / "scene_gt_info.json"), cam = load(scene / "scene_camera.json");
  const auto models_info = load(dir_ / "out/models/models_info.json");
  EXPECT_TRUE(fs::exists(dir_ / "out/models/obj_000007.ply"));
  EXPECT_TRUE(models_info.contains("3") && models_info.contains("7"));
  EXPECT_NEAR(models_info["3"]["diameter"].get<double>(), 2 * std::sqrt(40.0 * 40 + 30 * 30 + 20 * 20), 1e-3);
  int visible_instances = 0;
  for (int im = 0; im < 3; ++im) {
    const std::string key = std::to_string(im);
    char name[16];
    std::snprintf(name, sizeof name, "%06d", im);
    ASSERT_EQ(gt[key].size(), 4u);
    const auto& K = cam[key]["cam_K"];
    const Intrinsics k{K[0], K[4], K[2], K[5]};
    EXPECT_EQ(cam[key]["depth_scale"].get<double>(), 0.1);
    int w, h;
    const auto depth = read_image16((scene / "depth" / (std::string(name) + ".png")).string(), &w, &h);
    ASSERT_EQ(w, 160);
    std::vector<int> owner(size_t(w) * h, -1);
    for (size_t g = 0; g < 4; ++g) {
      char mname[32];
      std::snprintf(mname, sizeof mname, "%06d_%06zu.png", im, g);
      const Image8 mask = read_image8((scene / "mask" / mname).string(), 1);
      const Image8 visib = read_image8((scene / "mask_visib" / mname).string(), 1);
      int all = 0, vis = 0;
      int px_box[4] = {w, h, -1, -1};  // the visible pixels' box: x0, y0, x1, y1, then whole pixels
      for (size_t i = 0; i < mask.pixels.size(); ++i) {
        all += mask.pixels[i] > 0;
        vis += visib.pixels[i] > 0;
        if (visib.pixels[i]) {
          const int x = int(i % size_t(w)), y = int(i / size_t(w));
          px_box[0] = std::min(px_box[0], x), px_box[1] = std::min(px_box[1], y), px_box[2] = std::max(px_box[2], x), px_box[3] = std::max(px_box[3], y);
          EXPECT_TRUE(mask.pixels[i]) << "a visible pixel outside the silhouette";
          EXPECT_EQ(owner[i], -1) << "two instances visible in one pixel";
          owner[i] = int(g);
          EXPECT_GT(depth[i], 0) << "no depth on a visible pixel";
        }
      }
      const auto& in = info[key][g];
      EXPECT_EQ(in["px_count_all"].get<int>(), all);
      EXPECT_EQ(in["px_count_visib"].get<int>(), vis);
      EXPECT_NEAR(in["visib_fract"].get<double>(), all ? double(vis) / all : 0.0, 1e-9);
      if (vis > 0) {
        ++visible_instances;
        const auto& bo = in["bbox_obj"];
        const auto& bv = in["bbox_visib"];
        // bbox_visib in BOP's convention (x_max - x_min): what bop_box makes of the same
        // pixels' box in whole pixels, as run-bop writes its detections.
        const int whole[4] = {px_box[0], px_box[1], px_box[2] - px_box[0] + 1, px_box[3] - px_box[1] + 1};
        const std::array<int, 4> expected = bop::bop_box(whole);
        for (int i = 0; i < 4; ++i) EXPECT_EQ(bv[i].get<int>(), expected[size_t(i)]) << "bbox_visib[" << i << "]";
        EXPECT_GE(bv[0].get<int>(), bo[0].get<int>());
        EXPECT_LE(bv[0].get<int>() + bv[2].get<int>(), bo[0].get<int>() + bo[2].get<int>());
        // The recorded pose puts the (convex) box's centre inside its silhouette box.
        Pose p;
        for (int i = 0; i < 9; ++i) p.R(i / 3, i % 3) = gt[key][g]["cam_R_m2c"][i];
        for (int i = 0; i < 3; ++i) p.t[i] = gt[key][g]["cam_t_m2c"][i];
        EXPECT_LT((p.R * p.R.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-9);
        const Eigen::Vector2d c = k.project(p.t);
        EXPECT_TRUE(c.x() >= bo[0].get<int>() - 1 && c.x() <= bo[0].get<int>() + bo[2].get<int>() + 1 &&
                    c.y() >= bo[1].get<int>() - 1 && c.y() <= bo[1].get<int>() + bo[3].get<int>() + 1);
      }
    }
    for (size_t i = 0; i < depth.size(); ++i)
      if (owner[i] < 0) {
        EXPECT_EQ(depth[i], 0) << "depth where no object is visible";
      }
  }
  EXPECT_GT(visible_instances, 6);
}

// --camera-effects: the same scenes (poses, cameras, masks) with other pixels — a cast,
// blur and noise, not a different image.
TEST_F(SynthTest, CameraEffectsKeepTheScenes) {
  fs::create_directories(dir_ / "models");
  write_box(dir_ / "models/obj_000003.ply", 40, 30, 20);
  SynthOptions o;
  o.models_dir = (dir_ / "models").string();
  o.images = 2, o.objects = 2, o.width = 160, o.height = 120, o.seed = 5;
  o.out_dir = (dir_ / "plain").string();
  synthesize(ctx(), sched(), o);
  o.out_dir = (dir_ / "fx").string(), o.camera_effects = true;
  synthesize(ctx(), sched(), o);
  const auto text = [](const fs::path& p) { return std::string(std::istreambuf_iterator<char>(std::ifstream(p).rdbuf()), {}); };
  for (const char* f : {"scene_gt.json", "scene_camera.json", "scene_gt_info.json"})
    EXPECT_EQ(text(dir_ / "plain/test/000000" / f), text(dir_ / "fx/test/000000" / f)) << f;
  for (const char* im : {"000000.png", "000001.png"}) {
    const Image8 a = read_image8((dir_ / "plain/test/000000/rgb" / im).string(), 3), b = read_image8((dir_ / "fx/test/000000/rgb" / im).string(), 3);
    ASSERT_EQ(a.pixels.size(), b.pixels.size());
    double diff = 0, ma = 0, mb = 0;
    for (size_t i = 0; i < a.pixels.size(); ++i) diff += std::abs(int(a.pixels[i]) - int(b.pixels[i])), ma += a.pixels[i], mb += b.pixels[i];
    diff /= double(a.pixels.size());
    EXPECT_GT(diff, 1.0) << im << ": the effects must change the pixels";
    EXPECT_LT(diff, 60.0) << im << ": but keep the picture";
    EXPECT_NEAR(mb / ma, 1.0, 0.3) << im << ": gains stay within 0.75-1.25";
  }
}

// --object-px: each instance moved along its viewing ray so that its diameter projects to
// a size in the range (f x diameter / depth of its box's centre), its image position and
// rotation kept; a degenerate range is refused.
TEST_F(SynthTest, ObjectSizesFollowTheAskedRange) {
  fs::create_directories(dir_ / "models");
  write_box(dir_ / "models/obj_000003.ply", 40, 30, 20);  // diameter 2 x |(40, 30, 20)|
  write_box(dir_ / "models/obj_000007.ply", 4, 6, 3);     // a tiny one: placed as the table does, a few pixels
  SynthOptions o;
  o.models_dir = (dir_ / "models").string();
  o.images = 4, o.objects = 3, o.width = 320, o.height = 240, o.seed = 9;
  o.out_dir = (dir_ / "plain").string();
  synthesize(ctx(), sched(), o);
  o.out_dir = (dir_ / "sized").string(), o.object_px_min = 40, o.object_px_max = 80;
  synthesize(ctx(), sched(), o);
  auto load = [](const fs::path& p) { return nlohmann::json::parse(std::ifstream(p)); };
  const auto plain = load(dir_ / "plain/test/000000/scene_gt.json"), sized = load(dir_ / "sized/test/000000/scene_gt.json");
  const auto cam = load(dir_ / "sized/test/000000/scene_camera.json");
  const auto info = load(dir_ / "sized/models/models_info.json");
  int n = 0;
  for (const auto& [im, list] : sized.items()) {
    const double f = cam[im]["cam_K"][0];
    for (size_t k = 0; k < list.size(); ++k) {
      const auto& a = list[k];
      const auto& b = plain[im][k];
      const double d = info[std::to_string(int(a["obj_id"]))]["diameter"];
      // The boxes are centred on their origin: cam_t_m2c is the centre.
      const Eigen::Vector3d t(a["cam_t_m2c"][0], a["cam_t_m2c"][1], a["cam_t_m2c"][2]), t0(b["cam_t_m2c"][0], b["cam_t_m2c"][1], b["cam_t_m2c"][2]);
      const double px = f * d / t.z();
      EXPECT_GE(px, 40 - 1e-6) << im << " " << k;
      EXPECT_LE(px, 80 + 1e-6) << im << " " << k;
      EXPECT_NEAR(t.x() / t.z(), t0.x() / t0.z(), 1e-9) << "the same place in the image";
      EXPECT_NEAR(t.y() / t.z(), t0.y() / t0.z(), 1e-9) << "the same place in the image";
      EXPECT_EQ(a["cam_R_m2c"], b["cam_R_m2c"]) << "the same rotation";
      ++n;
    }
  }
  EXPECT_EQ(n, 12);
  // The source paths are absolute: run-bop --from-source may run from another folder.
  for (const auto& [id, m] : info.items()) EXPECT_TRUE(fs::path(std::string(m["source"])).is_absolute()) << id;
  o.object_px_min = 90;  // min > max
  EXPECT_THROW(synthesize(ctx(), sched(), o), std::invalid_argument);
  o.object_px_min = 4, o.out_dir = (dir_ / "far").string();  // 1.3 x 320 x 108 mm / 4 px: 11 m, beyond the depth maps
  EXPECT_THROW(synthesize(ctx(), sched(), o), std::invalid_argument);
  EXPECT_FALSE(fs::exists(dir_ / "far")) << "nothing written";
}

TEST_F(SynthTest, BadInputsGiveClearErrors) {
  SynthOptions o;
  o.models_dir = (dir_ / "nope").string();
  o.out_dir = (dir_ / "out").string();
  EXPECT_THROW(synthesize(ctx(), sched(), o), std::runtime_error);
  fs::create_directories(dir_ / "empty");
  o.models_dir = (dir_ / "empty").string();
  try {
    synthesize(ctx(), sched(), o);
    FAIL();
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("no .ply"), std::string::npos) << e.what();
  }
  o.width = 4;
  EXPECT_THROW(synthesize(ctx(), sched(), o), std::invalid_argument);
}

}  // namespace
}  // namespace osop::test

#include "eval/bop_eval.hpp"
#include "render/rasterizer.hpp"

namespace osop::test {
namespace {

// The ground truth scored as estimates is perfect on every metric, VSD included (the
// synthetic split has depth): an end-to-end check of synth, BOP I/O and evaluation.
TEST_F(SynthTest, GroundTruthScoresPerfectlyIncludingVsd) {
  fs::create_directories(dir_ / "in");
  write_box(dir_ / "in/obj_000003.ply", 40, 30, 20);
  write_box(dir_ / "in/obj_000007.ply", 25, 60, 35);
  SynthOptions o;
  o.models_dir = (dir_ / "in").string();
  o.out_dir = (dir_ / "out").string();
  o.images = 2, o.objects = 3, o.width = 200, o.height = 150, o.seed = 11;
  synthesize(ctx(), sched(), o);
  std::vector<bop::Estimate> ests;
  const auto gt = nlohmann::json::parse(std::ifstream(dir_ / "out/test/000000/scene_gt.json"));
  for (const auto& [im, list] : gt.items())
    for (const auto& g : list) {
      bop::Estimate e;
      e.scene_id = 0, e.im_id = std::stoi(im), e.obj_id = g["obj_id"], e.score = 1;
      for (int i = 0; i < 9; ++i) e.pose.R(i / 3, i % 3) = g["cam_R_m2c"][i];
      for (int i = 0; i < 3; ++i) e.pose.t[i] = g["cam_t_m2c"][i];
      ests.push_back(e);
    }
  Rasterizer raster(ctx(), sched());
  const eval::EvalResult r = eval::evaluate((dir_ / "out").string(), ests, {}, &raster);
  ASSERT_GT(r.targets, 0);
  ASSERT_EQ(r.metrics.size(), 3u) << r.vsd_note;
  EXPECT_EQ(r.metrics[0].name, "VSD");
  for (const auto& m : r.metrics) EXPECT_DOUBLE_EQ(m.ar, 1.0) << m.name;
  EXPECT_EQ(r.add_correct, r.targets);
}

TEST(Vsd, HandComputedCases) {
  const int w = 4, h = 1;
  const Intrinsics K{100, 100, 2, 0};
  const std::vector<double> taus = {0.05, 0.5};
  // Same surface: error 0. The estimate 20 mm behind a 100 mm object: cost at tau 0.05.
  const std::vector<float> test = {500, 500, 0, 0}, gt = {500, 500, 0, 0}, est_far = {520, 520, 0, 0};
  EXPECT_EQ(eval::vsd_errors(test, gt, gt, w, h, K, 15, taus, 100), std::vector<double>({0.0, 0.0}));
  const auto e = eval::vsd_errors(test, est_far, gt, w, h, K, 15, taus, 100);
  // est pixels are 20 mm behind the test surface (> delta) but visible through visib_gt.
  EXPECT_DOUBLE_EQ(e[0], 1.0);
  EXPECT_DOUBLE_EQ(e[1], 0.0);
  // Disjoint silhouettes: every pixel of the union is a mismatch.
  const std::vector<float> est_side = {0, 0, 500, 500};
  EXPECT_EQ(eval::vsd_errors({500, 500, 500, 500}, est_side, gt, w, h, K, 15, taus, 100), std::vector<double>({1.0, 1.0}));
  // Nothing visible at all: error 1.
  EXPECT_EQ(eval::vsd_errors(test, {0, 0, 0, 0}, {0, 0, 0, 0}, w, h, K, 15, taus, 100), std::vector<double>({1.0, 1.0}));
}

}  // namespace
}  // namespace osop::test

// ---- seeds make the same data under every compiler ------------------------------------
#include <xxhash.h>

#include "render/backgrounds.hpp"
#include "render/procedural_mesh.hpp"

namespace osop::test {
namespace {

// Procedural meshes (with their procedural textures and random part rotations) hashed for
// four seeds, against the values GCC 12 builds have always made. Several draws in one
// expression once made other meshes under clang (argument order is unspecified), so this
// fails in the clang sanitizer build if any draw's order is left to the compiler again.
TEST(Synth, SeedsMakeTheSameMeshesUnderEveryCompiler) {
  const BackgroundSource procedural;
  const std::pair<size_t, uint64_t> expected[] = {
      {150, 0xbf6d538c8800fca5ull}, {561, 0x7b249bfd4ba47061ull}, {1089, 0x5100e0f553011ee8ull}, {924, 0x4e5898509409a8faull}};
  for (int seed = 0; seed < 4; ++seed) {
    std::mt19937_64 rng(seed);
    const Mesh m = procedural_mesh(rng, procedural);
    const uint64_t h = XXH3_64bits(m.positions.data(), m.positions.size() * sizeof(m.positions[0])) ^
                       XXH3_64bits(m.texture.pixels.data(), m.texture.pixels.size());
    EXPECT_EQ(m.positions.size(), expected[seed].first) << "seed " << seed;
    EXPECT_EQ(h, expected[seed].second) << "seed " << seed;
  }
}

}  // namespace
}  // namespace osop::test
