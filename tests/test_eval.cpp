// BOP evaluation: hand-computed metric cases, symmetries, the results CSV, placeholder
// estimates, and the BOP toolkit's own numbers on the LM-O dev subset.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <unistd.h>

#include "eval/bop_eval.hpp"
#include "io/bop.hpp"
#include "eval/pose_error.hpp"

namespace osop::test {
namespace {

namespace fs = std::filesystem;
using eval::Points;

Pose make_pose(double angle, Eigen::Vector3d axis, Eigen::Vector3d t) {
  Pose p;
  p.R = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  p.t = t;
  return p;
}

TEST(PoseError, HandComputedCases) {
  const Points pts = {{10, 0, 0}, {-10, 0, 0}, {0, 20, 0}, {0, -20, 0}};
  const Pose gt = make_pose(0, {0, 0, 1}, {0, 0, 500});
  // A pure translation of (3, 4, 0): every point moves 5 mm.
  Pose est = gt;
  est.t += Eigen::Vector3d(3, 4, 0);
  EXPECT_NEAR(eval::add(est, gt, pts), 5.0, 1e-12);
  const std::vector<bop::Symmetry> identity = {bop::Symmetry{}};
  EXPECT_NEAR(eval::mssd(est, gt, pts, identity), 5.0, 1e-12);
  // MSPD: at z = 500 with f = 1000, 5 mm is 10 px.
  const Intrinsics K{1000, 1000, 320, 240};
  EXPECT_NEAR(eval::mspd(est, gt, pts, identity, K), 10.0, 1e-9);
  // 180 degrees about z: ADD = mean distance (20, 20, 40, 40) = 30; MSSD = 40.
  const Pose flip = make_pose(M_PI, {0, 0, 1}, {0, 0, 500});
  EXPECT_NEAR(eval::add(flip, gt, pts), 30.0, 1e-9);
  EXPECT_NEAR(eval::mssd(flip, gt, pts, identity), 40.0, 1e-9);
  // ...but the point set maps onto itself, so ADD-S is 0 and so is MSSD with that symmetry.
  EXPECT_NEAR(eval::adi(flip, gt, pts), 0.0, 1e-9);
  bop::ModelInfo info;
  info.diameter = 40;
  bop::Symmetry z180;
  z180.R = make_pose(M_PI, {0, 0, 1}, {0, 0, 0}).R;
  info.discrete = {z180};
  const auto syms = eval::symmetry_transformations(info);
  ASSERT_EQ(syms.size(), 2u);  // identity + the discrete one
  EXPECT_NEAR(eval::mssd(flip, gt, pts, syms), 0.0, 1e-9);
  // A continuous symmetry about z, discretised as the toolkit does: ceil(pi / 0.01) steps.
  bop::ModelInfo cyl;
  cyl.diameter = 40;
  cyl.continuous = {{Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0, 0, 0)}};
  EXPECT_EQ(eval::symmetry_transformations(cyl).size(), 315u);
  // Placeholders (identity rotation, zero translation: points at z = 0) never crash and
  // never count as correct.
  Pose zero;
  const double e = eval::mspd(zero, gt, pts, identity, K);
  EXPECT_FALSE(e < 1e9);
}

// Ids that are not ints (a float, or beyond int's range) are refused with BopError, not
// converted (found by fuzz_bop_json: 5.6e113 as an obj_id was undefined behaviour).
TEST(BopTargets, NonIntegerIdsAreRefused) {
  const fs::path p = fs::temp_directory_path() / ("osop_targets_" + std::to_string(::getpid()) + ".json");
  for (const char* bad : {"5.55556e+113", "1.5", "4294967296", "-3000000000", "\"7\""}) {
    std::ofstream(p) << "[{\"scene_id\": 2, \"im_id\": 3, \"obj_id\": " << bad << ", \"inst_count\": 1}]";
    EXPECT_ANY_THROW(bop::load_targets(p.string())) << bad;
  }
  std::ofstream(p) << "[{\"scene_id\": 2, \"im_id\": 3, \"obj_id\": 8, \"inst_count\": 1}]";
  const auto t = bop::load_targets(p.string());
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].obj_id, 8);
  fs::remove(p);
}

// A box of whole pixels in BOP's convention: a one-pixel object's box has sides 0, as the
// toolkit's calc_2d_bbox gives it; 'none' (negative sides) passes through.
TEST(BopBox, WholePixelsBecomeTheToolkitsConvention) {
  const int b[4] = {10, 20, 30, 5}, one[4] = {3, 4, 1, 1}, none[4] = {-1, -1, -1, -1};
  EXPECT_EQ(bop::bop_box(b), (std::array<int, 4>{10, 20, 29, 4}));
  EXPECT_EQ(bop::bop_box(one), (std::array<int, 4>{3, 4, 0, 0}));
  EXPECT_EQ(bop::bop_box(none), (std::array<int, 4>{-1, -1, -1, -1}));
}

TEST(BopResults, CsvRoundTripAndErrors) {
  const fs::path p = fs::temp_directory_path() / "osop_test_results.csv";
  bop::Estimate e;
  e.scene_id = 2, e.im_id = 3, e.obj_id = 5, e.score = 0.8113817796111107, e.time = 1.25;
  e.pose = make_pose(0.3, {1, 2, 3}, {137.76202993126824, 47.756579015302584, 997.9820234800013});
  bop::write_results(p.string(), {e, e});
  const auto back = bop::read_results(p.string());
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].score, e.score);  // %.17g round-trips doubles exactly
  EXPECT_EQ(back[1].pose.t, e.pose.t);
  EXPECT_EQ(back[0].pose.R, e.pose.R);
  EXPECT_EQ(back[0].time, 1.25);
  std::ofstream(p) << "scene_id,im_id,obj_id,score,R,t,time\n2,3,5,0.5,1 0 0 0 1 0 0 0,0 0 1,-1\n";
  try {
    bop::read_results(p.string());
    FAIL();
  } catch (const bop::BopError& err) {
    EXPECT_NE(std::string(err.what()).find("line 2"), std::string::npos) << err.what();
  }
  // Each field whole and sane (these were read as 2, used as NaN, or taken as a pose).
  const std::string header = "scene_id,im_id,obj_id,score,R,t,time\n", I = "1 0 0 0 1 0 0 0 1";
  for (const auto& [row, needle] : std::vector<std::pair<std::string, std::string>>{
           {"2.5,3,5,0.5," + I + ",0 0 1,1", "scene_id '2.5' is not an integer"},
           {"2,3,5,nan," + I + ",0 0 1,1", "score: nan is not finite"},
           {"2,3,5,0.5,1 0 0 0 nan 0 0 0 1,0 0 1,1", "R: nan is not finite"},
           {"2,3,5,0.5,1 0 0 0 2 0 0 0 1,0 0 1,1", "R is not a rotation"},
           {"2,3,5,0.5,-1 0 0 0 1 0 0 0 1,0 0 1,1", "R is not a rotation"},
           {"2,3,5,0.5," + I + ",0 0 1x,1", "t: '1x' is not a number"}}) {
    std::ofstream(p) << header << row << "\n";
    try {
      bop::read_results(p.string());
      ADD_FAILURE() << row << " was accepted";
    } catch (const bop::BopError& err) {
      EXPECT_NE(std::string(err.what()).find(needle), std::string::npos) << err.what();
    }
  }
  std::ofstream(p) << "wrong,header\n";
  EXPECT_THROW(bop::read_results(p.string()), bop::BopError);
  EXPECT_THROW(bop::read_results("/nonexistent.csv"), bop::BopError);
  fs::remove(p);
}

// The BOP toolkit's numbers for a real method's estimates on these 50 images
// (../shared/docs/BOP_EVAL.md): the default protocol and visib_gt_min = 0.1.
TEST(BopEval, ReproducesTheToolkitOnLmo) {
  const fs::path root = fs::path(OSOP_SHARED_DATA) / "lmo";
  const fs::path csv = fs::path(OSOP_SHARED_DATA) / "results/results_lmo-test.csv";
  if (!fs::exists(root / "test_targets_bop19.json") || !fs::exists(csv)) GTEST_SKIP() << "shared LM-O data absent";
  const auto ests = bop::read_results(csv.string());
  const eval::EvalResult r = eval::evaluate(root.string(), ests);
  EXPECT_EQ(r.targets, 365);
  EXPECT_EQ(r.estimates_considered, 352);
  ASSERT_EQ(r.metrics.size(), 2u);
  EXPECT_NEAR(r.metrics[0].ar, 0.619178, 1e-6);
  EXPECT_NEAR(r.metrics[1].ar, 0.812603, 1e-6);
  EXPECT_EQ(r.add_correct, 161);
  EXPECT_NE(r.vsd_note.find("skipped"), std::string::npos);
  const bop::DatasetCamera cam = bop::load_camera((root / "camera.json").string());
  EXPECT_EQ(cam.width, 640);
  EXPECT_NEAR(cam.K.fx, 572.4114, 1e-9);
  eval::EvalOptions o;
  o.visib_gt_min = 0.1;
  const eval::EvalResult r10 = eval::evaluate(root.string(), ests, o);
  EXPECT_EQ(r10.targets, 360);
  EXPECT_NEAR(r10.metrics[0].ar, 0.627778, 1e-6);
  EXPECT_NEAR(r10.metrics[1].ar, 0.823889, 1e-6);
}

}  // namespace
}  // namespace osop::test

#include "eval/detection.hpp"

namespace osop::test {
namespace {

TEST(BopEval, UnknownObjectIsRefused) {
  const fs::path root = fs::path(OSOP_SHARED_DATA) / "lmo";
  if (!fs::exists(root / "test_targets_bop19.json")) GTEST_SKIP() << "shared LM-O data absent";
  bop::Estimate e;
  e.scene_id = 2, e.im_id = 3, e.obj_id = 999, e.score = 1;
  try {
    eval::evaluate(root.string(), {e}, {});
    FAIL() << "an unknown object id was accepted";
  } catch (const bop::BopError& err) {
    EXPECT_NE(std::string(err.what()).find("object 999"), std::string::npos) << err.what();
  }
}

TEST(Detection, IouAndBestF1Sweep) {
  EXPECT_DOUBLE_EQ(eval::box_iou({0, 0, 10, 10}, {0, 0, 10, 10}), 1.0);
  EXPECT_DOUBLE_EQ(eval::box_iou({0, 0, 10, 10}, {5, 0, 10, 10}), 50.0 / 150.0);
  EXPECT_DOUBLE_EQ(eval::box_iou({0, 0, 10, 10}, {10, 0, 10, 10}), 0.0);  // touching
  EXPECT_DOUBLE_EQ(eval::mask_iou({1, 1, 0, 0}, {0, 1, 1, 0}), 1.0 / 3.0);
  // Three GT boxes; detections by decreasing score: hit, miss, hit, hit(duplicate of a hit).
  const std::vector<eval::GtBox> gt = {{0, 1, 5, {0, 0, 10, 10}}, {0, 1, 5, {50, 50, 10, 10}}, {0, 2, 5, {0, 0, 20, 20}}};
  const std::vector<eval::Detection> d = {{0, 1, 5, 0.9, {1, 1, 10, 10}},   // TP (IoU 81/119)
                                          {0, 1, 5, 0.8, {200, 0, 10, 10}}, // FP
                                          {0, 2, 5, 0.7, {0, 0, 20, 19}},   // TP
                                          {0, 1, 5, 0.6, {0, 0, 10, 10}},   // FP: box already taken
                                          {0, 2, 6, 0.5, {0, 0, 20, 20}}};  // FP: other object
  const eval::DetectionScores s = eval::detection_scores(d, gt);
  // Sweep: (P, R) = (1, 1/3), (1/2, 1/3), (2/3, 2/3), (1/2, 2/3), (2/5, 2/3): best F1 = 2/3 at 0.7.
  EXPECT_NEAR(s.best_f1, 2.0 / 3.0, 1e-12);
  EXPECT_NEAR(s.precision, 2.0 / 3.0, 1e-12);
  EXPECT_NEAR(s.recall, 2.0 / 3.0, 1e-12);
  EXPECT_DOUBLE_EQ(s.threshold, 0.7);
  EXPECT_NEAR(s.max_recall, 2.0 / 3.0, 1e-12);
}

}  // namespace
}  // namespace osop::test
