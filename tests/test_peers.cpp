// The peers' adapters (tools/peers): frames, units and intrinsics on noise-free renders of
// the bundled demo object. Whether LINE-MOD or PPF are good is not ours to guarantee; that
// a pose they find comes back in osop's frame (model -> camera, mm) is.
#include <Eigen/Geometry>

#include "eval/pose_error.hpp"
#include "peers/linemod_peer.hpp"
#include "peers/ppf_peer.hpp"
#include "render/synth.hpp"
#include "render/view_sampling.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

const std::string kModel = OSOP_ASSETS "/demo/demo_object.obj";
const Intrinsics kK{572.4, 573.6, 325.3, 242.0};
constexpr int W = 640, H = 480;

class PeersTest : public VkTest {
 protected:
  Mesh mesh = load_mesh(kModel);
  Eigen::Vector3d centre() const { return ((mesh.bbox_min + mesh.bbox_max) * 0.5f).cast<double>(); }
  // The object with the rotation of template view `v` (as seen along the ray through pixel
  // (u, v)), its centre at depth z there.
  Pose pose_at(const Eigen::Matrix3d& R_template, double u, double v, double z) const {
    const Eigen::Vector3d ray((u - kK.cx) / kK.fx, (v - kK.cy) / kK.fy, 1.0);
    Pose p;
    p.R = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), ray.normalized()).toRotationMatrix() * R_template;
    p.t = ray * z - p.R * centre();
    return p;
  }
  bop::SplitImage scene(const Pose& gt, bool depth) {
    Rasterizer raster(ctx(), sched());
    std::mt19937_64 rng(4);
    const ObjectScene s = render_object_scene(raster, raster.add_mesh(mesh), kK, gt, W, H, rng);
    bop::SplitImage img;
    img.obj_ids = {1}, img.rgb = s.rgb, img.K = kK;
    if (depth) img.depth_mm = s.depth;
    return img;
  }
  std::vector<Eigen::Vector3d> points() const {
    std::vector<Eigen::Vector3d> p;
    for (const auto& v : mesh.positions) p.push_back(v.cast<double>());
    return p;
  }
};

TEST_F(PeersTest, LinemodRecoversATemplatePoseInTheCameraFrame) {
  peers::LinemodOptions o;
  o.views = 42, o.inplane = 4, o.distances_mm = {700}, o.icp = false;
  TemplateViewOptions vo;
  vo.views = o.views, vo.inplane = o.inplane;
  const auto views = template_views(mesh, vo);
  const Pose gt = pose_at(views[37].pose.R, 420, 300, 700);  // off-centre: the ray correction matters
  for (bool depth : {false, true}) {
    o.depth = depth;
    Rasterizer raster(ctx(), sched());
    peers::LinemodPeer lm(raster, mesh, 1, kK.fx, o);
    const auto d = lm.estimate(scene(gt, depth));
    ASSERT_FALSE(d.empty()) << (depth ? "LINE-MOD (RGB-D)" : "LINE (RGB)") << ": no match";
    const Pose& e = d.front().estimate.pose;
    const double rot = rotation_angle_deg(e.R, gt.R), dt = (e.t - gt.t).norm();
    std::printf("%s: %zu templates, rotation error %.1f deg, translation error %.1f mm, score %.2f\n",
                depth ? "LINE-MOD" : "LINE", lm.templates(), rot, dt, d.front().estimate.score);
    EXPECT_LT(rot, 8.0);
    EXPECT_LT(dt, 0.1 * mesh.diameter);
    EXPECT_EQ(d.front().estimate.obj_id, 1);
  }
}

TEST_F(PeersTest, LinemodWithIcpLandsOnTheSurface) {
  peers::LinemodOptions o;
  o.views = 42, o.inplane = 4, o.distances_mm = {700};
  TemplateViewOptions vo;
  vo.views = o.views, vo.inplane = o.inplane;
  const auto views = template_views(mesh, vo);
  // Between templates (rotated 6 degrees off one) and at another depth: ICP closes the gap.
  const Eigen::Matrix3d R = Eigen::AngleAxisd(6 * M_PI / 180, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix() * views[37].pose.R;
  const Pose gt = pose_at(R, 300, 200, 760);
  Rasterizer raster(ctx(), sched());
  peers::LinemodPeer lm(raster, mesh, 1, kK.fx, o);
  const auto d = lm.estimate(scene(gt, true));
  ASSERT_FALSE(d.empty());
  const double add = eval::add(d.front().estimate.pose, gt, points());
  std::printf("LINE-MOD + ICP: ADD %.1f mm = %.3f d\n", add, add / mesh.diameter);
  EXPECT_LT(add, 0.1 * mesh.diameter);
}

TEST_F(PeersTest, PpfRecoversAPoseInTheCameraFrame) {
  peers::PpfPeer ppf(mesh, 1);
  Pose gt;
  gt.R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.3, 1, 0.2).normalized()).toRotationMatrix();
  gt.t = Eigen::Vector3d(-60, 40, 750) - gt.R * centre();
  const auto d = ppf.estimate(scene(gt, true));
  ASSERT_FALSE(d.empty()) << "PPF: no pose";
  double best = 1e9;
  for (const auto& x : d) best = std::min(best, eval::add(x.estimate.pose, gt, points()));
  std::printf("PPF: %zu poses, trained in %.1f s, best ADD %.1f mm = %.3f d (first %.3f d)\n", d.size(), ppf.train_seconds, best,
              best / mesh.diameter, eval::add(d.front().estimate.pose, gt, points()) / mesh.diameter);
  EXPECT_LT(best, 0.1 * mesh.diameter);
}

TEST_F(PeersTest, MissingDepthIsNamed) {
  peers::PpfPeer ppf(mesh, 1);
  Pose gt;
  gt.t = Eigen::Vector3d(0, 0, 700) - centre();
  try {
    ppf.estimate(scene(gt, false));
    FAIL() << "PPF ran without depth";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("no depth map"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace osop::test
