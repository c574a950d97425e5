// The compute rasterizer on exact cases (a cube against analytic ray casting, object
// coordinates that reproject to their own pixel, depth from xyz + pose, occlusion between
// instances, near-plane clipping) and against independent data: LM-O's bbox_obj, which the
// BOP toolkit's renderer computed on a 3x canvas.
#include <Eigen/Geometry>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "render/rasterizer.hpp"
#include "vk/error.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

namespace fs = std::filesystem;

Mesh cube_mesh(float half) {
  Mesh m;
  for (int i = 0; i < 8; ++i)
    m.positions.emplace_back(i & 1 ? half : -half, i & 2 ? half : -half, i & 4 ? half : -half);
  const int q[6][4] = {{0, 1, 3, 2}, {4, 6, 7, 5}, {0, 4, 5, 1}, {2, 3, 7, 6}, {0, 2, 6, 4}, {1, 5, 7, 3}};
  for (const auto& f : q) {
    m.faces.emplace_back(f[0], f[1], f[2]);
    m.faces.emplace_back(f[0], f[2], f[3]);
  }
  m.source = "cube";
  finalize_mesh(m);
  return m;
}

Pose pose_from(double ax, double ay, double az, Eigen::Vector3d t) {
  Pose p;
  p.R = (Eigen::AngleAxisd(az, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(ay, Eigen::Vector3d::UnitY()) *
         Eigen::AngleAxisd(ax, Eigen::Vector3d::UnitX()))
            .toRotationMatrix();
  p.t = t;
  return p;
}

// Analytic camera z of the first hit of pixel (x, y)'s ray with the cube, or -1.
double cube_depth(const Intrinsics& k, const Pose& p, double half, double x, double y) {
  const Eigen::Vector3d d((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0);
  const Eigen::Vector3d o = -p.R.transpose() * p.t, dm = p.R.transpose() * d;  // model frame
  double t0 = -1e30, t1 = 1e30;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(dm[a]) < 1e-15) {
      if (std::abs(o[a]) > half) return -1;
      continue;
    }
    double ta = (-half - o[a]) / dm[a], tb = (half - o[a]) / dm[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta), t1 = std::min(t1, tb);
  }
  return (t0 <= t1 && t0 > 0) ? t0 : -1;  // d.z = 1, so t is camera z
}

class RasterTest : public VkTest {};

TEST_F(RasterTest, CubeMatchesAnalyticRayCasting) {
  Rasterizer r(ctx(), sched());
  const float half = 50;
  const int cube = r.add_mesh(cube_mesh(half));
  RenderBatch b;
  b.width = 161, b.height = 121;  // odd sizes
  const Intrinsics k{300, 310, 80.3, 59.7};
  const std::vector<Pose> poses = {pose_from(0, 0, 0, {0, 0, 500}), pose_from(0.4, -0.7, 0.2, {12, -8, 420}),
                                   pose_from(1.1, 0.3, 2.0, {-30, 20, 600})};
  b.cameras.assign(poses.size(), k);
  b.instances = {{cube, poses}};
  const RenderOutput out = r.render(b);
  for (size_t v = 0; v < poses.size(); ++v) {
    int mismatched = 0, compared = 0;
    double worst = 0;
    for (int y = 0; y < b.height; ++y)
      for (int x = 0; x < b.width; ++x) {
        const double want = cube_depth(k, poses[v], half, x, y);
        const float got = out.depth[out.index(int(v), x, y)];
        if ((want > 0) != (got > 0)) {
          // Only at the silhouette: some pixel within 1 px must disagree with this one.
          bool boundary = false;
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx)
              boundary = boundary || (cube_depth(k, poses[v], half, x + dx, y + dy) > 0) != (want > 0);
          EXPECT_TRUE(boundary) << "view " << v << " pixel " << x << "," << y << " is off the silhouette";
          ++mismatched;
          continue;
        }
        if (want > 0) {
          worst = std::max(worst, std::abs(got - want) / want);
          ++compared;
          EXPECT_EQ(out.instance[out.index(int(v), x, y)], 1u);
        }
      }
    EXPECT_GT(compared, 1000) << "view " << v;
    EXPECT_LE(worst, 1e-4) << "view " << v;
    EXPECT_LT(mismatched, compared / 20) << "view " << v;
  }
}

// A 2048 x 2048 view has 4.2 M pixels: 65,536 groups of 64, one past lavapipe's group-count
// limit (the recorder splits the grid). A cube filling the view must cover every pixel,
// the last rows too.
TEST_F(RasterTest, ViewBeyondTheGroupLimitIsWhole) {
  Rasterizer r(ctx(), sched());
  const int cube = r.add_mesh(cube_mesh(50));
  RenderBatch b;
  const int S = 2048;
  b.width = b.height = S;
  b.cameras = {{3000, 3000, (S - 1) / 2.0, (S - 1) / 2.0}};
  b.instances = {{cube, {pose_from(0, 0, 0, {0, 0, 150})}}};  // its face 100 mm away fills the view
  const RenderOutput out = r.render(b);
  int missing = 0, covered = 0;
  for (size_t i = 0; i < size_t(S) * S; ++i) covered += out.instance[i] == 1u;
  // Each triangle covers half the view, 2.1 M pixels: lavapipe's loop limit once stopped
  // one invocation after 65,535 of them.
  EXPECT_EQ(covered, S * S);
  for (int y = S - 8; y < S; ++y)
    for (int x = 0; x < S; ++x) missing += out.instance[out.index(0, x, y)] != 1u || !(out.depth[out.index(0, x, y)] > 0);
  EXPECT_EQ(missing, 0) << "pixels of the last rows without the cube";
  EXPECT_NEAR(out.depth[out.index(0, S - 1, S - 1)], 100.0f, 1e-2f);
}

TEST_F(RasterTest, ObjectCoordinatesReprojectAndMatchDepth) {
  Rasterizer r(ctx(), sched());
  const fs::path model = fs::path(OSOP_SHARED_DATA) / "lmo/models/obj_000008.ply";
  const Mesh m = fs::exists(model) ? load_mesh(model.string()) : cube_mesh(60);
  const int id = r.add_mesh(m);
  RenderBatch b;
  b.width = 200, b.height = 150;
  const Intrinsics k{250, 250, 99.5, 74.5};
  const std::vector<Pose> poses = {pose_from(0.3, 0.5, -0.2, {5, -3, 700}), pose_from(-1.2, 2.5, 0.9, {-20, 15, 650})};
  b.cameras.assign(poses.size(), k);
  b.instances = {{id, poses}};
  const RenderOutput out = r.render(b);
  for (size_t v = 0; v < poses.size(); ++v) {
    double worst_px = 0, worst_depth = 0;
    int n = 0;
    for (int y = 0; y < b.height; ++y)
      for (int x = 0; x < b.width; ++x) {
        const size_t i = out.index(int(v), x, y);
        if (out.xyz[i * 4 + 3] == 0) continue;
        const Eigen::Vector3d X(out.xyz[i * 4], out.xyz[i * 4 + 1], out.xyz[i * 4 + 2]);
        const Eigen::Vector3d c = poses[v].apply(X);
        worst_px = std::max(worst_px, (k.project(c) - Eigen::Vector2d(x, y)).norm());
        worst_depth = std::max(worst_depth, std::abs(c.z() - out.depth[i]) / out.depth[i]);
        EXPECT_EQ(out.rgba[i * 4 + 3], 255);
        ++n;
      }
    EXPECT_GT(n, 500);
    EXPECT_LE(worst_px, 0.5) << "view " << v;
    EXPECT_LE(worst_depth, 1e-4) << "view " << v;
  }
}

TEST_F(RasterTest, NearerInstanceWinsAndNearPlaneClips) {
  Rasterizer r(ctx(), sched());
  const int cube = r.add_mesh(cube_mesh(40));
  RenderBatch b;
  b.width = 120, b.height = 90;
  b.cameras = {{150, 150, 60, 45}};
  b.instances = {{cube, {pose_from(0, 0, 0, {0, 0, 400})}}, {cube, {pose_from(0, 0, 0, {20, 0, 300})}}};
  RenderOutput out = r.render(b);
  EXPECT_EQ(out.instance[out.index(0, 62, 45)], 2u) << "the nearer cube covers the centre";
  EXPECT_NEAR(out.depth[out.index(0, 62, 45)], 260.0f, 1e-2);
  EXPECT_EQ(out.instance[out.index(0, 5, 45)], 0u);
  // A cube straddling the near plane: clipped, nothing in front of the plane.
  b.instances = {{cube, {pose_from(0, 0, 0, {0, 0, 30})}}};
  b.near_mm = 20;
  out = r.render(b);
  int covered = 0;
  for (size_t i = 0; i < out.depth.size(); ++i)
    if (out.instance[i]) {
      ++covered;
      EXPECT_GE(out.depth[i], 20.0f - 1e-3f);
    }
  EXPECT_GT(covered, 1000) << "the inside of the cube's far faces is visible through the clip";
}

TEST_F(RasterTest, BadBatchesAreRejected) {
  Rasterizer r(ctx(), sched());
  const int cube = r.add_mesh(cube_mesh(10));
  RenderBatch b;
  b.width = 32, b.height = 32;
  b.cameras = {{-5, 50, 16, 16}};
  b.instances = {{cube, {Pose{}}}};
  EXPECT_THROW(r.render(b), vk::Error);  // negative focal length
  b.cameras = {{50, 50, 16, 16}};
  b.instances = {{cube, {}}};
  EXPECT_THROW(r.render(b), vk::Error);  // no pose for the view
  b.instances = {{7, {Pose{}}}};
  EXPECT_THROW(r.render(b), vk::Error);  // unknown mesh
  b.instances = {{cube, {Pose{}}}};
  b.width = 0;
  EXPECT_THROW(r.render(b), vk::Error);
}

// bbox_obj of every ground-truth instance of the LM-O dev subset, rendered at its pose on a
// 3x canvas as the BOP toolkit does: the median per-side error must be within 2 px.
TEST_F(RasterTest, ReproducesLmoBboxObj) {
  const fs::path root = fs::path(OSOP_SHARED_DATA) / "lmo";
  if (!fs::exists(root / "test/000002/scene_gt_info.json")) GTEST_SKIP() << "shared LM-O data absent";
  auto load = [](const fs::path& p) { return nlohmann::json::parse(std::ifstream(p)); };
  const auto gt = load(root / "test/000002/scene_gt.json"), info = load(root / "test/000002/scene_gt_info.json");
  const auto cams = load(root / "test/000002/scene_camera.json");
  Rasterizer r(ctx(), sched());
  std::map<int, int> mesh_of;
  std::map<int, Mesh> meshes;
  double signed_sum[4] = {0, 0, 0, 0};
  std::map<int, std::vector<double>> errors;  // per object: per-instance max side error
  const int W = 640, H = 480;
  // Only the 50 images that ship (the GT file may list all 200).
  for (const auto& e : fs::directory_iterator(root / "test/000002/rgb")) {
    const std::string im = std::to_string(std::stoi(e.path().stem().string()));
    const auto& K = cams[im]["cam_K"];
    const Intrinsics k{K[0].get<double>(), K[4].get<double>(), K[2].get<double>(), K[5].get<double>()};
    for (size_t g = 0; g < gt[im].size(); ++g) {
      const int obj = gt[im][g]["obj_id"];
      if (!mesh_of.count(obj)) {
        char name[32];
        std::snprintf(name, sizeof name, "obj_%06d.ply", obj);
        meshes[obj] = load_mesh((root / "models" / name).string());
        mesh_of[obj] = r.add_mesh(meshes[obj]);
      }
      Pose p;
      for (int i = 0; i < 9; ++i) p.R(i / 3, i % 3) = gt[im][g]["cam_R_m2c"][i];
      for (int i = 0; i < 3; ++i) p.t[i] = gt[im][g]["cam_t_m2c"][i];
      // The window of the 3x canvas (x in [-W, 2W), y in [-H, 2H)) that holds the
      // projected vertices, plus a margin: the same pixels, far fewer to shade.
      const Mesh& mesh = meshes[obj];
      double u0 = 1e30, v0 = 1e30, u1 = -1e30, v1 = -1e30;
      for (const auto& x : mesh.positions) {
        const Eigen::Vector2d q = k.project(p.apply(x.cast<double>()));
        u0 = std::min(u0, q.x()), u1 = std::max(u1, q.x()), v0 = std::min(v0, q.y()), v1 = std::max(v1, q.y());
      }
      const int wx0 = std::max(-W, int(std::floor(u0)) - 3), wx1 = std::min(2 * W - 1, int(std::ceil(u1)) + 3);
      const int wy0 = std::max(-H, int(std::floor(v0)) - 3), wy1 = std::min(2 * H - 1, int(std::ceil(v1)) + 3);
      if (wx1 < wx0 || wy1 < wy0) continue;
      RenderBatch b;
      b.width = wx1 - wx0 + 1, b.height = wy1 - wy0 + 1;
      b.cameras = {{k.fx, k.fy, k.cx - wx0, k.cy - wy0}};
      b.instances = {{mesh_of[obj], {p}}};
      const RenderOutput out = r.render(b);
      int x0 = 1 << 30, y0 = 1 << 30, x1 = -1, y1 = -1;
      for (int y = 0; y < b.height; ++y)
        for (int x = 0; x < b.width; ++x)
          if (out.instance[out.index(0, x, y)]) x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
      const auto& want = info[im][g]["bbox_obj"];
      if (want[0].get<int>() == -1 || x1 < 0) continue;
      const double d[4] = {x0 + wx0 - want[0].get<double>(), y0 + wy0 - want[1].get<double>(),
                           x1 - x0 - want[2].get<double>(), y1 - y0 - want[3].get<double>()};
      for (int s = 0; s < 4; ++s) signed_sum[s] += d[s];
      errors[obj].push_back(std::max({std::abs(d[0]), std::abs(d[1]), std::abs(d[2]), std::abs(d[3])}));
    }
  }
  std::vector<double> all;
  for (auto& [obj, v] : errors) {
    std::sort(v.begin(), v.end());
    std::printf("obj %2d: %3zu instances, bbox_obj max-side error median %.1f px, p95 %.1f px\n", obj, v.size(),
                v[v.size() / 2], v[std::min(v.size() - 1, size_t(0.95 * v.size()))]);
    all.insert(all.end(), v.begin(), v.end());
  }
  ASSERT_FALSE(all.empty());
  std::printf("mean signed error x %.2f, y %.2f, w %.2f, h %.2f px\n", signed_sum[0] / all.size(),
              signed_sum[1] / all.size(), signed_sum[2] / all.size(), signed_sum[3] / all.size());
  std::sort(all.begin(), all.end());
  EXPECT_LE(all[all.size() / 2], 2.0) << "median over all instances";
}

}  // namespace
}  // namespace osop::test

namespace osop::test {
namespace {

// A textured quad facing the camera, lit with ambient 1 only: every pixel shows its texel.
// Checks the uv convention (v = 0 at the image top), bilinear sampling and NOCS.
TEST_F(RasterTest, TextureAndNocs) {
  Mesh m;
  m.positions = {{-50, -50, 0}, {50, -50, 0}, {50, 50, 0}, {-50, 50, 0}};
  m.uvs = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  m.faces = {{0, 1, 2}, {0, 2, 3}};
  m.texture = Image8{2, 2, 3, {255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255}};  // R G / B W
  m.source = "quad";
  finalize_mesh(m);
  Rasterizer r(ctx(), sched());
  const int id = r.add_mesh(m);
  RenderBatch b;
  b.width = 101, b.height = 101;
  b.cameras = {{500, 500, 50, 50}};
  b.instances = {{id, {pose_from(0, 0, 0, {0, 0, 500})}}};  // model y down = image down
  b.light.ambient = 1, b.light.diffuse = 0;
  const RenderOutput out = r.render(b);
  auto rgb = [&](int x, int y) {
    const size_t i = out.index(0, x, y) * 4;
    return Eigen::Vector3i(out.rgba[i], out.rgba[i + 1], out.rgba[i + 2]);
  };
  // The quad spans pixels 0..100, so u = x / 100: texel centres (u = 0.25, 0.75) sit at
  // pixels 25 and 75 and show one texel each.
  EXPECT_EQ(rgb(25, 25), Eigen::Vector3i(255, 0, 0)) << "top-left texel";
  EXPECT_EQ(rgb(75, 25), Eigen::Vector3i(0, 255, 0)) << "top-right texel";
  EXPECT_EQ(rgb(25, 75), Eigen::Vector3i(0, 0, 255)) << "bottom-left texel";
  EXPECT_EQ(rgb(75, 75), Eigen::Vector3i(255, 255, 255)) << "bottom-right texel";
  for (const int x : {50, 0}) {  // halfway between red and green (at x = 0 through wrapping)
    const Eigen::Vector3i mid = rgb(x, 25);
    EXPECT_NEAR(mid.x(), 128, 3) << x;
    EXPECT_NEAR(mid.y(), 128, 3) << x;
    EXPECT_NEAR(mid.z(), 0, 3) << x;
  }
  const size_t c = out.index(0, 50, 50) * 3;
  EXPECT_NEAR(out.nocs[c], 0.5f, 0.02f);
  EXPECT_NEAR(out.nocs[c + 1], 0.5f, 0.02f);
  const size_t tl = out.index(0, 0, 0) * 3;
  EXPECT_NEAR(out.nocs[tl], 0.0f, 0.02f);
}

}  // namespace
}  // namespace osop::test
