// View sampling, template crops, onboarding into a TemplateBank, and the bank's cache
// checks: round trip, stale (other model or parameters), corrupt and truncated files.
#include <Eigen/Geometry>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <fstream>

#include "pipeline/object_model.hpp"
#include "render/onboarding.hpp"
#include "render/rasterizer.hpp"
#include "render/view_sampling.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

namespace fs = std::filesystem;

TEST(ViewSampling, SpherePointsAndRotations) {
  EXPECT_EQ(sphere_points(2562).size(), 2562u);  // icosphere, 4 subdivisions
  EXPECT_EQ(sphere_points(1000).size(), 1000u);  // Fibonacci
  for (int n : {42, 1000})
    for (const auto& p : sphere_points(n)) ASSERT_NEAR(p.norm(), 1.0, 1e-12);
  for (const auto& d : {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0, 0, -1), Eigen::Vector3d(1, 2, 3).normalized()}) {
    const Eigen::Matrix3d R = look_at_rotation(d, 0.7);
    EXPECT_LT((R * R.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
    EXPECT_LT((R * d - Eigen::Vector3d(0, 0, -1)).norm(), 1e-12) << "the camera looks at the centre";
    // In-plane rotations spin about the optical axis only.
    const Eigen::Matrix3d R0 = look_at_rotation(d, 0.0);
    EXPECT_LT((R - Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()).toRotationMatrix() * R0).norm(), 1e-12);
  }
}

Mesh lmo_or_box() {
  const fs::path p = fs::path(OSOP_SHARED_DATA) / "lmo/models/obj_000001.ply";
  if (fs::exists(p)) return load_mesh(p.string());
  Mesh m;
  for (int i = 0; i < 8; ++i) m.positions.emplace_back(i & 1 ? 40 : -20, i & 2 ? 30 : -30, i & 4 ? 25 : -35);
  const int q[6][4] = {{0, 1, 3, 2}, {4, 6, 7, 5}, {0, 4, 5, 1}, {2, 3, 7, 6}, {0, 2, 6, 4}, {1, 5, 7, 3}};
  for (const auto& f : q) m.faces.emplace_back(f[0], f[1], f[2]), m.faces.emplace_back(f[0], f[2], f[3]);
  m.source = "box";
  finalize_mesh(m);
  return m;
}

TEST(ViewSampling, CropsAreCentredAndHoldTheObject) {
  const Mesh m = lmo_or_box();
  TemplateViewOptions o;
  o.views = 42, o.inplane = 3, o.size = 48;
  o.framing = TemplateViewOptions::Framing::Sphere;
  const auto views = template_views(m, o);
  ASSERT_EQ(views.size(), 126u);
  const Eigen::Vector3d centre = ((m.bbox_min + m.bbox_max) * 0.5f).cast<double>();
  for (const auto& v : views) {
    const Eigen::Vector2d c = v.camera.project(v.pose.apply(centre));
    ASSERT_NEAR(c.x(), (o.size - 1) / 2.0, 1e-6);
    ASSERT_NEAR(c.y(), (o.size - 1) / 2.0, 1e-6);
    for (const auto& p : m.positions) {
      const Eigen::Vector2d q = v.camera.project(v.pose.apply(p.cast<double>()));
      ASSERT_TRUE(q.x() > 0 && q.x() < o.size - 1 && q.y() > 0 && q.y() < o.size - 1) << "vertex outside the crop";
    }
  }
}

TEST(ViewSampling, BoundingBoxFramingMatchesTheEstimatorsCrop) {
  // Every template framed as the estimator frames an image crop: the projected bounding
  // box centred, its longer side crop_fill of the crop, whatever the in-plane rotation.
  const Mesh m = lmo_or_box();
  TemplateViewOptions o;
  o.views = 42, o.inplane = 5, o.size = 64;
  const auto views = template_views(m, o);
  ASSERT_EQ(views.size(), 210u);
  double min_side = 1e9, max_side = 0;
  for (const auto& v : views) {
    Eigen::Vector2d lo(1e9, 1e9), hi(-1e9, -1e9);
    for (const auto& p : m.positions) {
      const Eigen::Vector2d q = v.camera.project(v.pose.apply(p.cast<double>()));
      lo = lo.cwiseMin(q), hi = hi.cwiseMax(q);
    }
    const double side = std::max(hi.x() - lo.x(), hi.y() - lo.y());
    ASSERT_NEAR(side, o.crop_fill * o.size, 1e-6);
    ASSERT_NEAR((lo.x() + hi.x()) / 2, (o.size - 1) / 2.0, 1e-6);
    ASSERT_NEAR((lo.y() + hi.y()) / 2, (o.size - 1) / 2.0, 1e-6);
    min_side = std::min(min_side, v.camera.fx), max_side = std::max(max_side, v.camera.fx);
  }
  // The scale follows the view (a sphere framing would give one focal length for all).
  EXPECT_GT(max_side / min_side, 1.05);
}

TEST(ViewSampling, Stage1GridFramings) {
  // The box-framed grid (the trainer's, which the pretrained stage 1 learnt on) fills 0.8
  // of every template; the sphere-framed one has one focal length for every view.
  const Mesh m = lmo_or_box();
  const auto pre = template_views(m, pipeline::stage1_grid_options(TemplateViewOptions::Framing::BoundingBox));
  const auto scr = template_views(m, pipeline::stage1_grid_options(TemplateViewOptions::Framing::Sphere));
  ASSERT_EQ(pre.size(), size_t(nets::kStage1Templates));
  ASSERT_EQ(scr.size(), size_t(nets::kStage1Templates));
  const double fill = TemplateViewOptions{}.crop_fill, size = nets::kTemplateSize;
  for (size_t i = 0; i < pre.size(); ++i) {
    Eigen::Vector2d lo(1e9, 1e9), hi(-1e9, -1e9);
    for (const auto& p : m.positions) {
      const Eigen::Vector2d q = pre[i].camera.project(pre[i].pose.apply(p.cast<double>()));
      lo = lo.cwiseMin(q), hi = hi.cwiseMax(q);
    }
    ASSERT_NEAR(std::max(hi.x() - lo.x(), hi.y() - lo.y()), fill * size, 1e-6) << "template " << i;
    ASSERT_NEAR(scr[i].camera.fx, scr[0].camera.fx, 1e-9) << "template " << i;
  }
}

class OnboardingTest : public VkTest {
 protected:
  // One folder per test and process: ctest runs tests in parallel.
  fs::path dir_ = fs::temp_directory_path() /
                 ("osop_test_onboarding_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "_" +
                  std::to_string(::getpid()));
  void TearDown() override {
    fs::remove_all(dir_);
    VkTest::TearDown();
  }
};

// Large templates are rendered in fewer views per call: one call's maps stay under 256 MB
// (2,048 views of 256^2 once took 7.5 GB beside the bank, 13.5 GB peak for --size 256).
TEST_F(OnboardingTest, RenderBatchIsBoundedByMemory) {
  EXPECT_EQ(render_batch_views(64, 2048), size_t(256 << 20) / (64 * 64 * 56));
  EXPECT_EQ(render_batch_views(256, 2048), size_t(256 << 20) / (256 * 256 * 56));
  EXPECT_EQ(render_batch_views(32, 7), 7u);
  EXPECT_EQ(render_batch_views(8192, 2048), 1u);
  OnboardOptions o;
  o.views.views = 12, o.views.inplane = 8, o.views.size = 256;  // 96 templates, capped at 73 a call
  size_t calls = 0;
  const TemplateBank bank = onboard(ctx(), sched(), OSOP_ASSETS "/demo/demo_object.obj", o, [&](size_t, size_t) { ++calls; });
  EXPECT_EQ(bank.count(), 96u);
  EXPECT_EQ(calls, 2u);
}

// Options that make no bank, or too big a one, are refused before anything is allocated,
// each with its own reason.
TEST_F(OnboardingTest, EmptyOrOversizedBanksAreRefusedWithTheirReason) {
  const auto message = [&](int views, int inplane, int size) {
    OnboardOptions o;
    o.views.views = views, o.views.inplane = inplane, o.views.size = size;
    try {
      onboard(ctx(), sched(), OSOP_ASSETS "/demo/demo_object.obj", o);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(message(0, 12, 64).find("at least 1 view"), std::string::npos) << message(0, 12, 64);
  EXPECT_NE(message(12, 0, 64).find("at least 1 view, 1 in-plane rotation"), std::string::npos);
  EXPECT_NE(message(100000, 36, 64).find("osop's limit is"), std::string::npos) << message(100000, 36, 64);
}

TEST_F(OnboardingTest, BankRoundTripAndCacheChecks) {
  fs::create_directories(dir_);
  // A model file of our own so that it can be changed.
  const fs::path model = dir_ / "box.ply";
  {
    const Mesh m = lmo_or_box();
    std::ofstream f(model);
    f << "ply\nformat ascii 1.0\nelement vertex " << m.positions.size()
      << "\nproperty float x\nproperty float y\nproperty float z\nelement face " << m.faces.size()
      << "\nproperty list uchar int vertex_indices\nend_header\n";
    for (const auto& p : m.positions) f << p.x() << " " << p.y() << " " << p.z() << "\n";
    for (const auto& t : m.faces) f << "3 " << t[0] << " " << t[1] << " " << t[2] << "\n";
  }
  OnboardOptions o;
  o.views.views = 12, o.views.inplane = 2, o.views.size = 32;
  o.batch = 7;  // several batches, the last one partial
  size_t calls = 0;
  const TemplateBank bank = onboard(ctx(), sched(), model.string(), o, [&](size_t, size_t) { ++calls; });
  EXPECT_EQ(calls, 4u);
  ASSERT_EQ(bank.count(), 24u);
  // Every template shows the object, and its xyz reprojects to its own pixel.
  for (size_t t = 0; t < bank.count(); ++t) {
    int on = 0;
    double worst = 0;
    for (int y = 0; y < 32; ++y)
      for (int x = 0; x < 32; ++x) {
        const size_t i = size_t(y) * 32 + x;
        if (!bank.mask_of(t)[i]) continue;
        ++on;
        const Eigen::half* X = bank.xyz_of(t) + i * 3;
        const Eigen::Vector3d p{double(X[0]), double(X[1]), double(X[2])};
        worst = std::max(worst, (bank.views[t].camera.project(bank.views[t].pose.apply(p)) - Eigen::Vector2d(x, y)).norm());
      }
    EXPECT_GT(on, 50) << "template " << t;
    EXPECT_LT(worst, 0.6) << "template " << t << " (0.5 px plus fp16 storage)";
  }
  const std::string path = (dir_ / "templates.osopbank").string();
  bank.save(path);
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  EXPECT_TRUE(bank_is_current(path, model.string(), o));
  const TemplateBank back = TemplateBank::load(path);
  ASSERT_EQ(back.count(), bank.count());
  EXPECT_EQ(back.rgb, bank.rgb);
  EXPECT_EQ(back.mask, bank.mask);
  EXPECT_LT((back.views[5].pose.R - bank.views[5].pose.R).norm(), 1e-6);
  EXPECT_NEAR(back.views[5].camera.fx, bank.views[5].camera.fx, 1e-3);

  // Stale: other parameters, or the model file changed.
  OnboardOptions other = o;
  other.views.size = 64;
  EXPECT_FALSE(bank_is_current(path, model.string(), other));
  std::ofstream(model, std::ios::app) << "\n";
  EXPECT_FALSE(bank_is_current(path, model.string(), o));

  // Corrupt: one payload byte flipped.
  const auto size = fs::file_size(path);
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(std::streamoff(size - 100));
    f.put('\x5a');
  }
  try {
    TemplateBank::load(path);
    FAIL() << "a corrupt bank loaded";
  } catch (const BankError& e) {
    EXPECT_NE(std::string(e.what()).find("corrupt"), std::string::npos) << e.what();
  }
  // Truncated, and not a bank at all.
  fs::resize_file(path, size - 10);
  EXPECT_THROW(TemplateBank::load(path), BankError);
  std::ofstream(path, std::ios::trunc) << "hello";
  EXPECT_THROW(TemplateBank::load(path), BankError);
  EXPECT_FALSE(bank_is_current(path, model.string(), o));
  EXPECT_THROW(TemplateBank::load((dir_ / "missing.osopbank").string()), BankError);
}

// Found by fuzz_template_bank: a header claiming 2^32 templates in a small file asked for
// 580 GB (std::bad_alloc) before its size was compared with the file's.
// A slim bank (poses and cameras only, what the estimator's cache keeps) renders its
// templates again to the very pixels onboarding stored: same float poses, same rasterizer.
TEST_F(OnboardingTest, SlimBankRendersItsTemplatesAgainExactly) {
  fs::create_directories(dir_);
  const std::string model = OSOP_ASSETS "/demo/demo_object.obj";
  OnboardOptions o;
  o.views.views = 12, o.views.inplane = 3, o.views.size = 64;
  const TemplateBank bank = onboard(ctx(), sched(), model, o);
  ASSERT_TRUE(bank.has_maps());
  TemplateBank slim = bank;
  slim.drop_maps();
  const std::string path = (dir_ / "slim.osopbank").string();
  slim.save(path);
  const TemplateBank back = TemplateBank::load(path);
  EXPECT_FALSE(back.has_maps());
  ASSERT_EQ(back.count(), bank.count());
  EXPECT_LT(fs::file_size(path), 1024 + bank.count() * 64) << "64 bytes a template beside the header";
  for (size_t i = 0; i < bank.count(); ++i) {
    ASSERT_EQ(back.views[i].pose.R, bank.views[i].pose.R) << "poses are stored as onboarding rendered them";
    ASSERT_EQ(back.views[i].pose.t, bank.views[i].pose.t);
  }
  Rasterizer raster(ctx(), sched());
  const int id = raster.add_mesh(load_mesh(model, o.mesh));
  const size_t px = bank.pixels();
  for (size_t i : {size_t(0), size_t(7), bank.count() - 1}) {
    std::vector<uint8_t> rgb(px * 3), mask(px);
    std::vector<Eigen::half> xyz(px * 3);
    render_bank_templates(raster, id, back, i, 1, rgb.data(), mask.data(), xyz.data());
    EXPECT_TRUE(std::equal(rgb.begin(), rgb.end(), bank.rgb_of(i))) << "template " << i;
    EXPECT_TRUE(std::equal(mask.begin(), mask.end(), bank.mask_of(i))) << "template " << i;
    EXPECT_EQ(std::memcmp(xyz.data(), bank.xyz_of(i), px * 3 * 2), 0) << "template " << i;
  }
  // A slim bank whose header claims maps it does not have is refused, not read past its
  // end (the maps flag follows the payload hash: byte 116 of the packed header).
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    const uint32_t one = 1;
    f.seekp(116);
    f.write(reinterpret_cast<const char*>(&one), 4);
  }
  try {
    TemplateBank::load(path);
    ADD_FAILURE() << "a slim bank claiming maps was read";
  } catch (const BankError& e) {
    EXPECT_NE(std::string(e.what()).find("payload size does not match"), std::string::npos) << e.what();
  }
}

TEST(TemplateBankFile, CountsAreCheckedBeforeAllocating) {
  TemplateBank b;
  b.model_path = "model.ply";
  b.options.views = 2, b.options.inplane = 1, b.options.size = 8;
  b.views.resize(2);
  b.rgb.assign(2 * 64 * 3, 7);
  b.mask.assign(2 * 64, 1);
  b.xyz.assign(2 * 64 * 3, Eigen::half(0.5f));
  const std::string path = (fs::temp_directory_path() / ("osop_count_" + std::to_string(getpid()) + ".osopbank")).string();
  b.save(path);
  EXPECT_EQ(TemplateBank::load(path).count(), 2u);
  std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
  f.seekp(36);  // Header::count
  const uint32_t huge = 0xffffffffu;
  f.write(reinterpret_cast<const char*>(&huge), 4);
  f.close();
  for (const bool header_only : {true, false}) {
    try {
      header_only ? TemplateBank::load_header(path) : TemplateBank::load(path);
      ADD_FAILURE() << "a bank claiming 2^32 templates was read";
    } catch (const BankError& e) {
      EXPECT_NE(std::string(e.what()).find("payload size does not match its header"), std::string::npos) << e.what();
    }
  }
  fs::remove(path);
}

}  // namespace
}  // namespace osop::test
