// The estimator end to end: an LM-O object (never trained on) rendered by osop's
// rasterizer into RGB-D scenes over procedural backgrounds, eight random rotations; the
// pose from stage 1 -> 2 -> 3 -> Kabsch with the paper's RGB-D configuration (25
// hypotheses verified by depth fit, ICP) must be within ADD 0.1 diameter in every scene.
#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <unistd.h>

#include "eval/pose_error.hpp"
#include "pipeline/estimator.hpp"
#include "render/backgrounds.hpp"
#include "render/rasterizer.hpp"
#include "render/synth.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

namespace fs = std::filesystem;
const std::string kWeights = OSOP_ASSETS "/weights/osop.safetensors";
const std::string kPretrained = OSOP_ASSETS "/pretrained/mobilenet_v2_imagenet.safetensors";

class PipelineTest : public VkTest {};

const std::string kDriller = OSOP_SHARED_DATA "/lmo/models/obj_000008.ply";
const int kW = 640, kH = 480;
const Intrinsics kK{572.4, 573.6, 325.3, 242.0};

// The driller onboarded with 162 x 12 templates; box_grid: stage 1's descriptor grid framed
// by each template's bounding box (ObjectOptions::stage1_grid_box), else by the sphere.
pipeline::ObjectModel load_driller(pipeline::Networks& nets, bool box_grid) {
  pipeline::ObjectOptions oo;
  oo.onboard.views.views = 162, oo.onboard.views.inplane = 12, oo.onboard.views.size = 64;
  oo.stage1_grid_box = box_grid;
  return pipeline::load_object(nets, kDriller, oo);
}

// Scene s of the sequence rng(11) draws: a random rotation, the driller's centre at
// (40 (s - 1), 20, 900) mm, over a procedural background. Scenes are drawn in order.
struct DrillerScene {
  Pose gt;
  ObjectScene scene;
};
DrillerScene next_scene(Rasterizer& raster, int id, const Mesh& mesh, int s, std::mt19937_64& rng) {
  DrillerScene d;
  d.gt.R = random_rotation(rng);
  const Eigen::Vector3d c = ((mesh.bbox_min + mesh.bbox_max) * 0.5f).cast<double>();
  d.gt.t = Eigen::Vector3d(40.0 * (s - 1), 20.0, 900.0) - d.gt.R * c;
  d.scene = render_object_scene(raster, id, kK, d.gt, kW, kH, rng);
  return d;
}

std::vector<Eigen::Vector3d> model_points(const Mesh& mesh) {
  std::vector<Eigen::Vector3d> pts;
  for (const auto& v : mesh.positions) pts.push_back(v.cast<double>());
  return pts;
}

TEST_F(PipelineTest, RecoversAnLmoPoseFromRgbd) {
  if (!fs::exists(kDriller)) GTEST_SKIP() << kDriller << " is absent (../shared/data): skipping the end-to-end case";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = load_driller(nets, false);
  const std::vector<Eigen::Vector3d> pts = model_points(obj.mesh);
  Rasterizer raster(ctx(), sched());
  const int id = raster.add_mesh(obj.mesh);
  std::mt19937_64 rng(11);
  int within = 0;
  const int scenes = 8;
  for (int s = 0; s < scenes; ++s) {
    const DrillerScene d = next_scene(raster, id, obj.mesh, s, rng);
    pipeline::EstimatorOptions eo;
    eo.hypotheses = 25, eo.icp = true;
    pipeline::Estimator est(nets, eo);
    const pipeline::EstimateResult r = est.estimate(d.scene.rgb, kK, &d.scene.depth, obj);
    ASSERT_FALSE(r.estimates.empty()) << "scene " << s << ": no instance found";
    const double add = eval::add(r.estimates.front().pose, d.gt, pts);
    std::printf("scene %d: ADD %.1f mm = %.3f d, %d/%d inliers, %.2f s\n", s, add, add / obj.mesh.diameter,
                r.estimates.front().inliers, r.estimates.front().matches, r.times.total);
    within += add < 0.1 * obj.mesh.diameter;
  }
  EXPECT_EQ(within, scenes) << "poses within ADD 0.1 d";
}

// Stage 1 on the bounding-box-framed descriptor grid splits the driller of the scene above
// whose seed is 6 into its grip and its head, and the pose of either fragment alone is
// wrong (0.5 and 0.8 d); solved as one instance (EstimatorOptions::merge_gap) the union
// fits better and its pose is right.
TEST_F(PipelineTest, MergesTheFragmentsStage1SplitAnObjectInto) {
  if (!fs::exists(kDriller)) GTEST_SKIP() << kDriller << " is absent (../shared/data): skipping the end-to-end case";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = load_driller(nets, true);
  const std::vector<Eigen::Vector3d> pts = model_points(obj.mesh);
  Rasterizer raster(ctx(), sched());
  const int id = raster.add_mesh(obj.mesh);
  std::mt19937_64 rng(11);
  DrillerScene d;
  for (int s = 0; s <= 6; ++s) d = next_scene(raster, id, obj.mesh, s, rng);  // the test above's scenes, in order, to reach the seventh
  for (double gap : {0.0, 0.25}) {
    pipeline::EstimatorOptions eo;
    eo.hypotheses = 25, eo.icp = true, eo.merge_gap = gap;
    pipeline::Estimator est(nets, eo);
    const pipeline::EstimateResult r = est.estimate(d.scene.rgb, kK, &d.scene.depth, obj);
    ASSERT_FALSE(r.estimates.empty()) << "merge_gap " << gap << ": no instance found";
    const pipeline::Estimate& e = r.estimates.front();
    const double add = eval::add(e.pose, d.gt, pts) / obj.mesh.diameter;
    std::printf("merge_gap %.2f: ADD %.3f d, %d stage-1 component(s), %zu instances\n", gap, add, e.stage1_parts, r.estimates.size());
    if (gap == 0) {
      EXPECT_EQ(e.stage1_parts, 1);
      EXPECT_GT(add, 0.1) << "stage 1 no longer splits this driller: the case no longer tests merging";
    } else {
      EXPECT_GE(e.stage1_parts, 2) << "the fragments were not merged";
      EXPECT_LT(add, 0.1);
    }
  }
}

}  // namespace
}  // namespace osop::test
