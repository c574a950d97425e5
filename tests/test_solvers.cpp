// Pose solvers: PnP+RANSAC and Kabsch+RANSAC on synthetic matches (exact, then 2 px / 2 mm
// noise with 50 % outliers), degenerate input, and point-to-plane ICP on a rendered depth
// map from a 5 degree / 10 mm perturbation.
#include <Eigen/Geometry>
#include <filesystem>
#include <random>

#include "pose/solvers.hpp"
#include "render/rasterizer.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

namespace fs = std::filesystem;

struct Scene {
  Pose gt;
  std::vector<Eigen::Vector3d> obj, cam;
  std::vector<Eigen::Vector2d> img;
};

Scene make_scene(int n, double pixel_noise, double mm_noise, double outliers, uint32_t seed, const Intrinsics& K) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-60, 60), im(0, 640);
  std::normal_distribution<double> g(0, 1);
  Scene s;
  s.gt.R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, -1, 0.4).normalized()).toRotationMatrix();
  s.gt.t = {30, -20, 800};
  // Draws written out last to first, the order these scenes were made in: the order of
  // function arguments is unspecified, and Vector3d(u(rng), u(rng), u(rng)) gave other
  // points under clang (first to last) than under GCC (last to first).
  const auto draw3 = [&](auto& d) {
    const double z = d(rng), y = d(rng), x = d(rng);
    return Eigen::Vector3d(x, y, z);
  };
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d x = draw3(u);
    const Eigen::Vector3d c = s.gt.apply(x);
    s.obj.push_back(x);
    const bool out = i < int(outliers * n);
    if (out) {
      const double py = im(rng) * 0.75, px = im(rng);
      s.img.emplace_back(px, py);
      s.cam.push_back(Eigen::Vector3d(0, 0, 800) + 3 * draw3(u));
    } else {
      const double ny = g(rng), nx = g(rng);
      s.img.push_back(K.project(c) + pixel_noise * Eigen::Vector2d(nx, ny));
      s.cam.push_back(c + mm_noise * draw3(g));
    }
  }
  return s;
}

const Intrinsics kK{572.4, 573.6, 325.3, 242.0};

TEST(Solvers, PnpExactAndRobust) {
  const Scene exact = make_scene(50, 0, 0, 0, 1, kK);
  pose::PoseResult r = pose::solve_pnp_ransac(exact.obj, exact.img, kK);
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_LT((r.pose.R - exact.gt.R).norm(), 1e-6);
  EXPECT_LT((r.pose.t - exact.gt.t).norm() / exact.gt.t.z(), 1e-6);
  const Scene noisy = make_scene(400, 2.0, 0, 0.5, 2, kK);
  r = pose::solve_pnp_ransac(noisy.obj, noisy.img, kK);
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_LT(rotation_angle_deg(r.pose.R, noisy.gt.R), 2.0);
  EXPECT_LT((r.pose.t - noisy.gt.t).norm(), 0.02 * noisy.gt.t.z());
  EXPECT_GT(r.inliers.size(), 150u);
  EXPECT_NEAR(r.score, 0.5, 0.1) << "half the matches are outliers";
  EXPECT_LT(r.rms, 4.0);
}

TEST(Solvers, KabschExactAndRobust) {
  const Scene exact = make_scene(30, 0, 0, 0, 3, kK);
  pose::PoseResult r = pose::kabsch_ransac(exact.obj, exact.cam);
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_LT((r.pose.R - exact.gt.R).norm(), 1e-6);
  EXPECT_LT((r.pose.t - exact.gt.t).norm() / exact.gt.t.z(), 1e-6);
  const Scene noisy = make_scene(400, 0, 2.0, 0.5, 4, kK);
  r = pose::kabsch_ransac(noisy.obj, noisy.cam);
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_LT(rotation_angle_deg(r.pose.R, noisy.gt.R), 2.0);
  EXPECT_LT((r.pose.t - noisy.gt.t).norm(), 0.02 * noisy.gt.t.z());
}

TEST(Solvers, DegenerateInputGivesNoPose) {
  const Scene s = make_scene(10, 0, 0, 0, 5, kK);
  pose::PoseResult r = pose::solve_pnp_ransac({s.obj.begin(), s.obj.begin() + 3}, {s.img.begin(), s.img.begin() + 3}, kK);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.reason.find("fewer than 4"), std::string::npos) << r.reason;
  std::vector<Eigen::Vector3d> line;
  std::vector<Eigen::Vector2d> line_img;
  for (int i = 0; i < 10; ++i) line.emplace_back(i * 10.0, 0, 0), line_img.emplace_back(300 + i, 200);
  r = pose::solve_pnp_ransac(line, line_img, kK);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.reason.find("collinear"), std::string::npos) << r.reason;
  EXPECT_FALSE(pose::kabsch_ransac(line, line).ok);
  EXPECT_FALSE(pose::kabsch_ransac({s.obj[0], s.obj[1]}, {s.cam[0], s.cam[1]}).ok);
  r = pose::icp_point_to_plane(s.obj, s.gt, {}, {});
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.reason.find("no valid depth"), std::string::npos) << r.reason;
}

class IcpTest : public VkTest {};

TEST_F(IcpTest, ConvergesFromFiveDegreesAndTenMillimetres) {
  const fs::path model = fs::path(OSOP_SHARED_DATA) / "lmo/models/obj_000008.ply";
  if (!fs::exists(model)) GTEST_SKIP() << "shared LM-O model absent";
  const Mesh mesh = load_mesh(model.string());
  Rasterizer r(ctx(), sched());
  const int id = r.add_mesh(mesh);
  Pose gt;
  gt.R = Eigen::AngleAxisd(2.2, Eigen::Vector3d(0.3, 0.8, -0.5).normalized()).toRotationMatrix();
  gt.t = {20, -10, 900};
  Pose init = gt;
  init.R = Eigen::AngleAxisd(5 * M_PI / 180, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix() * gt.R;
  init.t += Eigen::Vector3d(6, -8, 0);  // 10 mm
  RenderBatch b;
  b.width = 320, b.height = 240;
  const Intrinsics K{572.4 / 2, 573.6 / 2, 160, 120};
  b.cameras = {K, K};
  b.instances = {{id, {gt, init}}};
  const RenderOutput out = r.render(b);
  std::vector<float> depth(out.depth.begin(), out.depth.begin() + 320 * 240);
  std::vector<Eigen::Vector3d> pts, nrm;
  pose::depth_to_cloud(depth, 320, 240, K, &pts, &nrm);
  ASSERT_GT(pts.size(), 1000u);
  // Model points: those visible at the initial pose (its render's object coordinates).
  std::vector<Eigen::Vector3d> model_pts;
  for (int i = 0; i < 320 * 240; i += 3) {
    const size_t k = size_t(320 * 240 + i);
    if (out.xyz[k * 4 + 3] > 0) model_pts.emplace_back(out.xyz[k * 4], out.xyz[k * 4 + 1], out.xyz[k * 4 + 2]);
  }
  const pose::PoseResult res = pose::icp_point_to_plane(model_pts, init, pts, nrm);
  ASSERT_TRUE(res.ok) << res.reason;
  EXPECT_LT(rotation_angle_deg(res.pose.R, gt.R), 1.0) << "from " << rotation_angle_deg(init.R, gt.R) << " degrees";
  EXPECT_LT((res.pose.t - gt.t).norm(), 2.0) << "from " << (init.t - gt.t).norm() << " mm";
  EXPECT_GT(res.score, 0.9) << "the visible model points lie on the observed surface";
}

}  // namespace
}  // namespace osop::test
