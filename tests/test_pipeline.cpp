// The estimator's input checks (the end-to-end accuracy case is tests/test_accuracy.cpp).
#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <unistd.h>

#include "eval/detection.hpp"
#include "eval/pose_error.hpp"
#include "nets/stage2.hpp"
#include "pipeline/colour.hpp"
#include "pipeline/contour_refinement.hpp"
#include "pipeline/edge_fit.hpp"
#include "pipeline/mask_completion.hpp"
#include "pipeline/estimator.hpp"
#include "pipeline/view_refinement.hpp"
#include "render/backgrounds.hpp"
#include "render/onboarding.hpp"
#include "render/rasterizer.hpp"
#include "render/synth.hpp"
#include "render/view_sampling.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

namespace fs = std::filesystem;
const std::string kWeights = OSOP_ASSETS "/weights/osop.safetensors";
const std::string kPretrained = OSOP_ASSETS "/pretrained/mobilenet_v2_imagenet.safetensors";

const char* const kDemo = OSOP_ASSETS "/demo/demo_object.obj";

// The demo object's bank at its smallest: 12 views, one in-plane rotation.
pipeline::ObjectOptions tiny_bank() {
  pipeline::ObjectOptions oo;
  oo.onboard.views.views = 12, oo.onboard.views.inplane = 1, oo.onboard.views.size = 64;
  return oo;
}

// 42 views x 6 in-plane, cells weighted by each template's mask (RGB's stage 2): a bank
// whose in-plane step (60 deg) the turned crops divide.
pipeline::ObjectOptions turned_bank() {
  pipeline::ObjectOptions oo = tiny_bank();
  oo.onboard.views.views = 42, oo.onboard.views.inplane = 6;
  oo.cells_template_masked = true;
  return oo;
}

class PipelineTest : public VkTest {
 protected:
  static constexpr Intrinsics kK{572.4, 573.6, 319.5, 239.5};
  // The object tilted 0.6 rad about (1, 1, 0), its box centre on the optical axis at
  // `distance_d` diameters, rendered on a 640 x 480 background (seed 5).
  ObjectScene tilted_scene(const pipeline::ObjectModel& obj, double distance_d) {
    Pose gt;
    gt.R = Eigen::AngleAxisd(0.6, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
    const Eigen::Vector3d c = ((obj.mesh.bbox_min + obj.mesh.bbox_max) * 0.5f).cast<double>();
    gt.t = Eigen::Vector3d(0, 0, distance_d * obj.mesh.diameter) - gt.R * c;
    Rasterizer raster(ctx(), sched());
    std::mt19937_64 rng(5);
    return render_object_scene(raster, raster.add_mesh(obj.mesh), kK, gt, 640, 480, rng);
  }
};

TEST_F(PipelineTest, RejectsIntrinsicsThatDoNotFitTheImage) {
  EXPECT_THROW(pipeline::check_intrinsics({500, 500, 320, 240}, 160, 120), std::invalid_argument);
  EXPECT_THROW(pipeline::check_intrinsics({-1, 500, 80, 60}, 160, 120), std::invalid_argument);
  EXPECT_NO_THROW(pipeline::check_intrinsics({150, 150, 80, 60}, 160, 120));
  try {
    pipeline::check_intrinsics({500, 500, 320, 240}, 160, 120);
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("outside the 160x120 image"), std::string::npos) << e.what();
  }
}

// Instances from the stage-1 mask: components above the threshold, largest first; with
// hysteresis each grows through connected pixels above the lower threshold, so two
// confident pieces of one object joined by a weaker band become one instance with the
// object's extent.
TEST(Components, ThresholdAndHysteresis) {
  const int w = 12, h = 5;
  std::vector<float> m(size_t(w) * h, 0.0f);
  for (int y = 1; y <= 3; ++y) {
    for (int x = 1; x <= 3; ++x) m[size_t(y) * w + x] = 0.9f;   // a confident piece
    for (int x = 4; x <= 6; ++x) m[size_t(y) * w + x] = 0.3f;   // a weaker band
    for (int x = 7; x <= 8; ++x) m[size_t(y) * w + x] = 0.8f;   // another confident piece
  }
  m[size_t(2) * w + 11] = 0.3f;  // weak and alone: never an instance
  const auto plain = pipeline::components(m, w, h, 0.5f);
  ASSERT_EQ(plain.size(), 2u);
  EXPECT_EQ(plain[0].pixels, 9);
  EXPECT_EQ(plain[0].x1 - plain[0].x0 + 1, 3);
  const auto grown = pipeline::components(m, w, h, 0.5f, 0.25f);
  ASSERT_EQ(grown.size(), 1u);
  EXPECT_EQ(grown[0].pixels, 24);
  EXPECT_EQ(grown[0].x0, 1);
  EXPECT_EQ(grown[0].x1, 8);
  EXPECT_NEAR(grown[0].mean, (9 * 0.9 + 9 * 0.3 + 6 * 0.8) / 24, 1e-6);
  // Seeds (Stage1Fuse::Grow): only the second piece is confident in the seed map, and the
  // component still grows over the whole connected extent of `map`; a seed map confident
  // nowhere gives no component, and one of another size is refused.
  std::vector<float> seeds(m.size(), 0.0f);
  seeds[size_t(2) * w + 8] = 0.9f;
  const auto seeded = pipeline::components(m, w, h, 0.5f, 0.25f, &seeds);
  ASSERT_EQ(seeded.size(), 1u);
  EXPECT_EQ(seeded[0].pixels, 24);
  EXPECT_EQ(seeded[0].x0, 1);
  const std::vector<float> none(m.size(), 0.0f);
  EXPECT_TRUE(pipeline::components(m, w, h, 0.5f, 0.25f, &none).empty());
  const std::vector<float> wrong(3, 1.0f);
  EXPECT_THROW(pipeline::components(m, w, h, 0.5f, 0.25f, &wrong), std::invalid_argument);
}

// Fragments of one object (EstimatorOptions::merge_gap): the gap between two components'
// boxes is the pixels between them along the axis where they lie farthest apart (0 where
// they touch or overlap), and their union has both pixel sets, the joint box and the
// pixel-weighted mean.
TEST(Components, GapAndMerge) {
  const int w = 12, h = 6;
  std::vector<float> m(size_t(w) * h, 0.0f);
  for (int y = 0; y <= 2; ++y)
    for (int x = 0; x <= 2; ++x) m[size_t(y) * w + x] = 0.9f;  // 9 px at x 0-2, y 0-2
  for (int y = 3; y <= 4; ++y)
    for (int x = 6; x <= 7; ++x) m[size_t(y) * w + x] = 0.6f;  // 4 px at x 6-7, y 3-4 (3 columns apart, touching rows)
  m[size_t(5) * w + 11] = 0.7f;                                 // 1 px at (11, 5)
  const auto c = pipeline::components(m, w, h, 0.5f);
  ASSERT_EQ(c.size(), 3u);
  EXPECT_EQ(pipeline::box_gap(c[0], c[1]), 3);
  EXPECT_EQ(pipeline::box_gap(c[1], c[0]), 3);
  EXPECT_EQ(pipeline::box_gap(c[1], c[2]), 3);  // 3 columns (8-10) and 0 rows apart
  EXPECT_EQ(pipeline::box_gap(c[0], c[2]), 8);
  EXPECT_EQ(pipeline::box_gap(c[0], c[0]), 0);
  const pipeline::Component u = pipeline::merge_components(c[0], {&c[1], &c[2]});
  EXPECT_EQ(u.pixels, 14);
  EXPECT_EQ(u.indices.size(), 14u);
  EXPECT_EQ(u.x0, 0);
  EXPECT_EQ(u.y0, 0);
  EXPECT_EQ(u.x1, 11);
  EXPECT_EQ(u.y1, 5);
  EXPECT_NEAR(u.mean, (9 * 0.9 + 4 * 0.6 + 0.7) / 14, 1e-6);
  const pipeline::Component alone = pipeline::merge_components(c[1], {});
  EXPECT_EQ(alone.pixels, 4);
  EXPECT_EQ(alone.x0, 6);
}

// A third stage-1 pass that only grows large components (EstimatorOptions::
// stage1_third_grows_from): in the wider map a weak bridge joins a large piece to its
// fragment and a small piece to its neighbour. Only the large piece grows (its score kept,
// the fragment it took in dropped, its cells given the wider map's values); the small piece
// and its neighbour stay two components.
TEST(Components, TheWiderMapGrowsOnlyLargeComponents) {
  const int w = 20, h = 6;
  std::vector<float> m(size_t(w) * h, 0.0f);
  const auto fill = [&](std::vector<float>& v, int x0, int x1, int y0, int y1, float p) {
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) v[size_t(y) * w + x] = p;
  };
  fill(m, 0, 5, 1, 3, 0.9f);    // large: 6 x 3 cells
  fill(m, 8, 9, 1, 2, 0.8f);    // its fragment
  fill(m, 13, 14, 1, 2, 0.9f);  // small: 2 x 2 cells
  fill(m, 17, 18, 1, 2, 0.8f);  // its neighbour
  std::vector<float> wider = m;
  fill(wider, 6, 7, 2, 2, 0.4f);    // a weak bridge from the large piece to its fragment
  fill(wider, 15, 16, 1, 1, 0.4f);  // and one from the small piece to its neighbour
  const auto comps = pipeline::components(m, w, h, 0.5f, 0.25f);
  ASSERT_EQ(comps.size(), 4u);
  std::vector<float> map = m;
  const auto out = pipeline::grow_large_components(comps, map, wider, w, h, 0.5f, 0.25f, 5);
  ASSERT_EQ(out.size(), 3u);
  EXPECT_EQ(out[0].pixels, 18 + 2 + 4);  // the large piece, the bridge and the fragment
  EXPECT_EQ(out[0].x0, 0);
  EXPECT_EQ(out[0].x1, 9);
  EXPECT_NEAR(out[0].mean, 0.9, 1e-6);  // the large piece's own score
  EXPECT_EQ(out[1].pixels, 4);
  EXPECT_EQ(out[2].pixels, 4);
  EXPECT_EQ(out[1].x1 - out[1].x0 + out[2].x1 - out[2].x0, 2);  // the small ones unjoined
  EXPECT_FLOAT_EQ(map[size_t(2) * w + 6], 0.4f);   // the grown cells take the wider map's values ...
  EXPECT_FLOAT_EQ(map[size_t(1) * w + 15], 0.0f);  // ... the small ones' bridge does not
  // A bar above every component's side grows none; a wider map of another size is refused.
  std::vector<float> untouched = m;
  const auto none = pipeline::grow_large_components(comps, untouched, wider, w, h, 0.5f, 0.25f, 7);
  ASSERT_EQ(none.size(), 4u);
  for (size_t k = 0; k < none.size(); ++k) EXPECT_EQ(none[k].pixels, comps[k].pixels);
  EXPECT_EQ(untouched, m);
  EXPECT_THROW(pipeline::grow_large_components(comps, untouched, std::vector<float>(3, 1.0f), w, h, 0.5f, 0.25f, 5),
               std::invalid_argument);
}

// The second stage-1 pass's map is brought to the first's size by this: pixel centres
// aligned (a 2x upsample puts each source value at 0.25 / 0.75 between its neighbours),
// edges clamped, a constant map stays constant.
TEST(ResizeBilinear, CentresAlignedAndEdgesClamped) {
  const std::vector<float> m{0, 1, 2, 3};  // 4 x 1
  const auto up = pipeline::resize_bilinear(m, 4, 1, 8, 2);
  ASSERT_EQ(up.size(), 16u);
  const float want[8] = {0, 0.25f, 0.75f, 1.25f, 1.75f, 2.25f, 2.75f, 3};
  for (int x = 0; x < 8; ++x) {
    EXPECT_NEAR(up[size_t(x)], want[x], 1e-6) << x;
    EXPECT_NEAR(up[size_t(8 + x)], want[x], 1e-6) << x;
  }
  const auto down = pipeline::resize_bilinear(up, 8, 2, 4, 1);
  for (int x = 0; x < 4; ++x) EXPECT_NEAR(down[size_t(x)], 0.5f * (want[2 * x] + want[2 * x + 1]), 1e-6) << x;
  const auto flat = pipeline::resize_bilinear(std::vector<float>(15, 0.7f), 5, 3, 13, 7);
  for (float v : flat) EXPECT_NEAR(v, 0.7f, 1e-6);
  EXPECT_THROW(pipeline::resize_bilinear(m, 3, 1, 8, 2), std::invalid_argument);
}

// A corrupt onboarding cache is found by its checksum and rebuilt, never used.
// RGB verification's silhouette score: soft IoU inside a window, clipped to the map.
TEST(SoftIou, WindowedAndSoft) {
  const int w = 8, h = 6;
  std::vector<float> depth(size_t(w) * h, 0.0f), map(size_t(w) * h, 0.0f);
  for (int y = 1; y < 4; ++y)
    for (int x = 1; x < 5; ++x) depth[size_t(y) * w + x] = 500.0f;  // 12 pixels rendered
  EXPECT_DOUBLE_EQ(pipeline::soft_iou(depth, map, w, h, 0, 0, w, h), 0.0);
  for (int y = 1; y < 4; ++y)
    for (int x = 1; x < 5; ++x) map[size_t(y) * w + x] = 1.0f;
  EXPECT_DOUBLE_EQ(pipeline::soft_iou(depth, map, w, h, -5, -5, 100, 100), 1.0);
  map[size_t(5) * w + 7] = 1.0f;  // mask outside the silhouette ...
  EXPECT_DOUBLE_EQ(pipeline::soft_iou(depth, map, w, h, 0, 0, w, h), 12.0 / 13.0);
  EXPECT_DOUBLE_EQ(pipeline::soft_iou(depth, map, w, h, 0, 0, 6, 5), 1.0) << "... but outside the window";
  for (int x = 1; x < 5; ++x) map[size_t(1) * w + x] = 0.5f;  // a soft row: min 0.5 each
  EXPECT_DOUBLE_EQ(pipeline::soft_iou(depth, map, w, h, 0, 0, 6, 5), 10.0 / 12.0);
  EXPECT_DOUBLE_EQ(pipeline::soft_iou(depth, map, w, h, 3, 3, 3, 5), 0.0) << "an empty window";
  EXPECT_THROW(pipeline::soft_iou(depth, std::vector<float>(5), w, h, 0, 0, w, h), std::invalid_argument);
}

// Without ObjectOptions::trained_stage2 onboarding skips the trained vectors; the trained
// stage 2 then refuses the object, and asking for them later computes them from the same
// cache (equal to a fresh onboarding's), the stage-1 descriptor kept.
// Colour agreement (pipeline/colour.hpp): a hue agrees with itself at any brightness and
// across the circle's seam (359 vs 1 deg), a slight cast keeps most of it, another hue and
// an achromatic grey share nothing; black and white are told apart; empty is 0.
TEST(ColourTest, HuesAgreeAcrossBrightnessAndTheSeam) {
  const auto of = [](std::initializer_list<std::array<uint8_t, 3>> px) {
    pipeline::ColourHistogram h;
    for (const auto& p : px) h.add(p[0], p[1], p[2]);
    return h;
  };
  const auto red = of({{200, 20, 20}}), dark_red = of({{100, 10, 10}});
  EXPECT_NEAR(pipeline::colour_agreement(red, dark_red), 1.0, 1e-9);
  // Hue 359 and 1 deg (r max, g and b a hair apart): the same two bins.
  EXPECT_GT(pipeline::colour_agreement(of({{200, 20, 23}}), of({{200, 23, 20}})), 0.99);
  EXPECT_GT(pipeline::colour_agreement(red, of({{200, 60, 20}})), 0.5) << "a 13-deg cast keeps most of the agreement";
  EXPECT_LT(pipeline::colour_agreement(red, of({{20, 200, 20}})), 1e-9) << "green is not red";
  EXPECT_LT(pipeline::colour_agreement(red, of({{128, 128, 128}})), 1e-9) << "grey is not red";
  EXPECT_LT(pipeline::colour_agreement(of({{10, 10, 10}}), of({{250, 250, 250}})), 1e-9);
  EXPECT_EQ(pipeline::colour_agreement(red, pipeline::ColourHistogram{}), 0.0);
  // Two colours half and half agree with one of them by sqrt(1/2).
  EXPECT_NEAR(pipeline::colour_agreement(red, of({{100, 10, 10}, {20, 200, 20}})), std::sqrt(0.5), 1e-9);
}

// region_colours reads every image pixel of each listed cell's block: a 2 x 2 map over an
// 8 x 8 image whose left half is red and right half green.
TEST(ColourTest, RegionColoursReadTheCellsBlocks) {
  Image8 img{8, 8, 3, std::vector<uint8_t>(8 * 8 * 3, 0)};
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 8; ++x) img.pixels[size_t(y * 8 + x) * 3 + (x < 4 ? 0 : 1)] = 200;
  pipeline::ColourHistogram red, green;
  red.add(200, 0, 0), green.add(0, 200, 0);
  const pipeline::ColourHistogram left = pipeline::region_colours(img, {0, 2}, 2, 2);
  EXPECT_DOUBLE_EQ(left.total, 32.0) << "two 4 x 4 blocks";
  EXPECT_NEAR(pipeline::colour_agreement(left, red), 1.0, 1e-9);
  EXPECT_NEAR(pipeline::colour_agreement(pipeline::region_colours(img, {1}, 2, 2), green), 1.0, 1e-9);
  EXPECT_NEAR(pipeline::colour_agreement(pipeline::region_colours(img, {0, 1}, 2, 2), red), std::sqrt(0.5), 1e-9);
  EXPECT_THROW(pipeline::region_colours(img, {4}, 2, 2), std::out_of_range);
  EXPECT_EQ(pipeline::region_colours(img, {}, 2, 2).total, 0.0);
}

// edge_fit: a silhouette on the outline of a lighter disc (the disc darker on a light
// ground, too: the sign is dropped) fits ~1; moved off it by more than the search reach,
// or over a flat image, it fits 0; an empty silhouette fits 0; sizes must agree.
TEST(EdgeFitTest, OutlinesOnTheImagesEdgesFit) {
  const int W = 96, H = 80;
  const auto disc = [&](double cx, double cy, double r) {
    std::vector<float> m(size_t(W) * H, 0.0f);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) m[size_t(y) * W + x] = std::hypot(x - cx, y - cy) <= r ? 1.0f : 0.0f;
    return m;
  };
  const auto image = [&](const std::vector<float>& m, uint8_t in, uint8_t out) {
    Image8 img{W, H, 3, std::vector<uint8_t>(size_t(W) * H * 3)};
    for (size_t i = 0; i < m.size(); ++i)
      for (int c = 0; c < 3; ++c) img.pixels[i * 3 + c] = m[i] > 0.5f ? in : out;
    return img;
  };
  const std::vector<float> at = disc(48, 40, 20);
  const pipeline::ImageGradients light = pipeline::image_gradients(image(at, 220, 30));
  const pipeline::ImageGradients dark = pipeline::image_gradients(image(at, 30, 220));
  EXPECT_GT(pipeline::edge_fit(light, at), 0.9);
  EXPECT_GT(pipeline::edge_fit(dark, at), 0.9);
  EXPECT_GT(pipeline::edge_fit(light, disc(49, 40, 20)), 0.8) << "a pixel off: within the search reach";
  EXPECT_LT(pipeline::edge_fit(light, disc(60, 40, 20)), 0.25) << "12 px off: only where the two outlines cross";
  EXPECT_EQ(pipeline::edge_fit(pipeline::image_gradients(image(at, 120, 120)), at), 0.0) << "no edges";
  EXPECT_EQ(pipeline::edge_fit(light, std::vector<float>(size_t(W) * H, 0.0f)), 0.0) << "nothing rendered";
  EXPECT_THROW(pipeline::edge_fit(light, std::vector<float>(10, 1.0f)), std::invalid_argument);
  // The silhouette of a window only (the disc's box and a pixel more a side): the same fit.
  std::vector<float> window;
  for (int y = 19; y < 62; ++y)
    for (int x = 27; x < 70; ++x) window.push_back(at[size_t(y) * W + x]);
  EXPECT_DOUBLE_EQ(pipeline::edge_fit(light, window, 27, 19, 43, 43), pipeline::edge_fit(light, at));
  EXPECT_THROW(pipeline::edge_fit(light, window, 60, 19, 43, 43), std::invalid_argument) << "a window past the image";
  EXPECT_THROW(pipeline::edge_fit(light, window, 27, 19, 42, 43), std::invalid_argument) << "a silhouette of another size";
}

// Completing a fragment by colour: a dark disc on yellow and purple stripes, stage 1 sure of
// its left half only. A window that reaches past the disc joins the right half (the box
// becomes the disc's); one that does not reach past it leaks and joins nothing; a colour
// neither the disc nor the ring shows does not join; another component's cells are not
// taken; a band of the disc's colour running out of the window leaks; an image all of the
// disc's colour joins nothing.
TEST(MaskCompletionTest, CompletesAFragmentByItsColours) {
  const int W = 240, H = 200, cx = 120, cy = 100, r = 22;
  Image8 img{W, H, 3, std::vector<uint8_t>(size_t(W) * H * 3)};
  const auto in_disc = [&](int x, int y) { return std::hypot(x - cx, y - cy) <= r; };
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      uint8_t* p = &img.pixels[(size_t(y) * W + x) * 3];
      const bool yellow = ((x + y) / 4) % 2 == 0;
      const uint8_t c[3] = {uint8_t(in_disc(x, y) ? 35 : yellow ? 230 : 120), uint8_t(in_disc(x, y) ? 35 : yellow ? 210 : 40),
                            uint8_t(in_disc(x, y) ? 38 : yellow ? 40 : 150)};
      std::copy(c, c + 3, p);
    }
  std::vector<float> map(size_t(W) * H, 0.0f);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < cx; ++x)
      if (in_disc(x, y)) map[size_t(y) * W + x] = 0.9f;
  const std::vector<pipeline::Component> comps = pipeline::components(map, W, H, 0.5f);
  ASSERT_EQ(comps.size(), 1u);
  const pipeline::Component& half = comps[0];
  EXPECT_LT(half.x1, cx);
  pipeline::ColourCompletion o;
  o.window = 1.0;
  const pipeline::Completed whole = pipeline::complete_by_colour(half, img, map, W, H, 0.25f, o);
  EXPECT_FALSE(whole.leaked);
  int disc_pixels = 0;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) disc_pixels += in_disc(x, y);
  EXPECT_EQ(whole.component.pixels, half.pixels + whole.joined);
  EXPECT_EQ(whole.component.pixels, disc_pixels) << "the disc, and nothing of the stripes";
  EXPECT_EQ(whole.component.x0, cx - r);
  EXPECT_EQ(whole.component.x1, cx + r);
  EXPECT_EQ(whole.component.mean, half.mean) << "the stage-1 score stays the component's";
  o.window = 0.3;  // 14 cells: the disc reaches 23 past the fragment's box
  const pipeline::Completed short_window = pipeline::complete_by_colour(half, img, map, W, H, 0.25f, o);
  EXPECT_TRUE(short_window.leaked);
  EXPECT_EQ(short_window.joined, 0);
  EXPECT_EQ(short_window.component.pixels, half.pixels);
  o.window = 0;
  EXPECT_EQ(pipeline::complete_by_colour(half, img, map, W, H, 0.25f, o).joined, 0) << "0: off";
  // A patch of a colour neither the disc nor the ring shows (green), beside the disc: not the
  // object's for want of evidence, so it does not join.
  Image8 green = img;
  for (int y = cy - 6; y < cy + 6; ++y)
    for (int x = cx + r + 1; x < cx + r + 9; ++x) {
      uint8_t* p = &green.pixels[(size_t(y) * W + x) * 3];
      p[0] = 40, p[1] = 200, p[2] = 60;
    }
  o.window = 1.0;
  const pipeline::Completed with_green = pipeline::complete_by_colour(half, green, map, W, H, 0.25f, o);
  EXPECT_FALSE(with_green.leaked);
  EXPECT_EQ(with_green.component.pixels, disc_pixels) << "the unseen colour joined";
  // Another component's cells (above the free threshold) are not taken.
  std::vector<float> other = map;
  for (int y = 0; y < H; ++y)
    for (int x = cx + 8; x < W; ++x) other[size_t(y) * W + x] = 0.3f;
  const pipeline::Completed blocked = pipeline::complete_by_colour(half, img, other, W, H, 0.25f, o);
  EXPECT_FALSE(blocked.leaked);
  for (int i : blocked.component.indices) EXPECT_LT(i % W, cx + 8);
  EXPECT_LT(blocked.component.pixels, disc_pixels);
  // A band of the disc's colour from the disc on past the window: the growth follows it to
  // the window's border, leaked.
  Image8 band = img;
  for (int y = cy - 5; y < cy + 5; ++y)
    for (int x = cx; x < W; ++x)
      for (int c = 0; c < 3; ++c) band.pixels[(size_t(y) * W + x) * 3 + c] = img.pixels[(size_t(cy) * W + cx) * 3 + c];
  const pipeline::Completed leaked = pipeline::complete_by_colour(half, band, map, W, H, 0.25f, o);
  EXPECT_TRUE(leaked.leaked);
  EXPECT_EQ(leaked.component.pixels, half.pixels);
  // Everything the disc's colour: nothing tells object from background, nothing joins.
  Image8 flat = img;
  for (size_t i = 0; i < flat.pixels.size(); ++i) flat.pixels[i] = img.pixels[(size_t(cy) * W + cx) * 3 + i % 3];
  EXPECT_EQ(pipeline::complete_by_colour(half, flat, map, W, H, 0.25f, o).joined, 0);
  EXPECT_THROW(pipeline::complete_by_colour(half, img, std::vector<float>(10, 0.0f), W, H, 0.25f, o), std::invalid_argument);
  o.ratio = 0;
  EXPECT_THROW(pipeline::complete_by_colour(half, img, map, W, H, 0.25f, o), std::invalid_argument);
}

// A map twice as fine as the image: only cells of odd x and odd y hold a pixel's centre. A
// component on a cell without one has no colours, so nothing can be likelier under them, and
// nothing joins (an empty histogram once gave NaN densities, whose ratio test let cells in).
TEST(MaskCompletionTest, AComponentWithoutPixelsJoinsNothing) {
  const int W = 20, H = 20, mw = 2 * W, mh = 2 * H;
  Image8 img{W, H, 3, std::vector<uint8_t>(size_t(W) * H * 3, 90)};
  std::vector<float> map(size_t(mw) * mh, 0.0f);
  map[size_t(11) * mw + 10] = 0.9f;  // cell (10, 11): x even, no pixel under it
  const std::vector<pipeline::Component> comps = pipeline::components(map, mw, mh, 0.5f);
  ASSERT_EQ(comps.size(), 1u);
  pipeline::ColourCompletion o;
  o.window = 2.0;  // cell (11, 11), which has pixel (5, 5), lies inside the window, off its border
  const pipeline::Completed c = pipeline::complete_by_colour(comps[0], img, map, mw, mh, 0.25f, o);
  EXPECT_EQ(c.joined, 0);
  EXPECT_FALSE(c.leaked);
  EXPECT_EQ(c.component.pixels, 1);
}

// The object's colours come from its rendered templates: a scene of the object agrees with
// them far more on the object's pixels than on the background's; the estimator reports
// each instance's agreement and, with colour_weight, scores by it (score x colour^w, the
// instances and poses unchanged); a negative weight is refused.
TEST_F(PipelineTest, ColourWeightScoresInstancesByTheObjectsColours) {
  if (!fs::exists(kWeights) || !fs::exists(kPretrained)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, tiny_bank());
  const ObjectScene scene = tilted_scene(obj, 5.0);
  std::vector<int> on, off;
  for (int i = 0; i < 640 * 480; ++i) (scene.depth[size_t(i)] > 0 ? on : off).push_back(i);
  const pipeline::ColourHistogram& model = obj.colours(nets);
  EXPECT_GT(model.total, 1000.0);
  const double c_on = pipeline::colour_agreement(model, pipeline::region_colours(scene.rgb, on, 640, 480));
  const double c_off = pipeline::colour_agreement(model, pipeline::region_colours(scene.rgb, off, 640, 480));
  EXPECT_GT(c_on, 0.8);
  EXPECT_LT(c_off, c_on - 0.3) << "the background agrees nearly as well as the object";
  pipeline::EstimatorOptions eo;
  eo.max_instances = 3;
  const pipeline::EstimateResult plain = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, nullptr, obj);
  eo.colour_weight = 2;
  const pipeline::EstimateResult weighted = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, nullptr, obj);
  ASSERT_FALSE(plain.estimates.empty());
  ASSERT_EQ(weighted.estimates.size(), plain.estimates.size());
  for (const pipeline::Estimate& w : weighted.estimates) {
    const auto p = std::find_if(plain.estimates.begin(), plain.estimates.end(), [&](const pipeline::Estimate& e) { return e.stage1_rank == w.stage1_rank; });
    ASSERT_NE(p, plain.estimates.end());
    EXPECT_GE(w.colour, 0.0);
    EXPECT_LE(w.colour, 1.0);
    EXPECT_DOUBLE_EQ(w.colour, p->colour);
    EXPECT_NEAR(w.score, p->score * w.colour * w.colour, 1e-12);
    EXPECT_TRUE(w.pose.R.isApprox(p->pose.R, 1e-12)) << "the weight changes scores only";
  }
  eo.colour_weight = -1;
  EXPECT_THROW(pipeline::Estimator(nets, eo), std::invalid_argument);
}

// The edge fit on a rendered scene: the object's own outline lies on the image's edges,
// the outline moved sideways by 0.15 d far less; every estimate reports the fit of the
// outline at its own pose (with the edge in the RGB hypotheses' verification too).
TEST_F(PipelineTest, EdgeFitMeasuresTheOutlineAtThePose) {
  if (!fs::exists(kWeights) || !fs::exists(kPretrained)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, tiny_bank());
  const ObjectScene scene = tilted_scene(obj, 5.0);
  const pipeline::ImageGradients g = pipeline::image_gradients(scene.rgb);
  Rasterizer raster(ctx(), sched());
  const int mesh = raster.add_mesh(obj.mesh);
  const auto silhouette = [&](const Pose& p) {
    std::mt19937_64 rng(1);
    const std::vector<float> depth = render_object_scene(raster, mesh, kK, p, 640, 480, rng).depth;
    std::vector<float> m(depth.size());
    for (size_t i = 0; i < m.size(); ++i) m[i] = depth[i] > 0 ? 1.0f : 0.0f;
    return m;
  };
  std::vector<float> own(scene.depth.size());
  for (size_t i = 0; i < own.size(); ++i) own[i] = scene.depth[i] > 0 ? 1.0f : 0.0f;
  const double at_object = pipeline::edge_fit(g, own);
  Pose gt;  // tilted_scene's pose, moved sideways
  gt.R = Eigen::AngleAxisd(0.6, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  gt.t = Eigen::Vector3d(0.15 * obj.mesh.diameter, 0, 5.0 * obj.mesh.diameter) - gt.R * ((obj.mesh.bbox_min + obj.mesh.bbox_max) * 0.5f).cast<double>();
  const double moved = pipeline::edge_fit(g, silhouette(gt));
  EXPECT_GT(at_object, 0.45) << "dark parts of the object meet dark stripes of the background";
  EXPECT_LT(moved, at_object - 0.2);
  pipeline::EstimatorOptions eo;
  eo.rgb_edge_verify = true;
  const pipeline::EstimateResult r = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, nullptr, obj);
  ASSERT_FALSE(r.estimates.empty());
  for (const pipeline::Estimate& e : r.estimates) {
    EXPECT_GE(e.edge_fit, 0.0);
    EXPECT_LE(e.edge_fit, 1.0);
    EXPECT_NEAR(e.edge_fit, pipeline::edge_fit(g, silhouette(e.pose)), 1e-9);
  }
}

// Contour refinement: the demo object's pose put 4 % too far, 0.03 d aside and turned 4 deg
// is pulled back onto its outline in the image (ADD 0.20 d to within 0.1 d);
// a flat image moves nothing; levels 0 is the start untouched; bad options are refused;
// in the estimator only RGB poses move.
// The contour refinement's view of `mesh` (added to `raster` as `id`) in a 640 x 480 image
// of intrinsics K; `raster` and `mesh` must outlive it.
pipeline::ContourModel contour_model(Rasterizer& raster, int id, const Mesh& mesh, const Intrinsics& K) {
  pipeline::ContourModel m;
  m.box = [&mesh, K](const Pose& p) { return pipeline::pose_box(mesh, p, K, 640, 480); };
  m.render = [&raster, id](const Pose& p, const Intrinsics& k, int w, int h) {
    RenderBatch b;
    b.width = w, b.height = h, b.cameras = {k}, b.instances = {{id, {p}}};
    return raster.render(b);
  };
  m.diameter = mesh.diameter;
  return m;
}

TEST_F(PipelineTest, ContourRefinementPullsAPoseOntoTheObjectsOutline) {
  if (!fs::exists(kWeights) || !fs::exists(kPretrained)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, tiny_bank());
  const ObjectScene scene = tilted_scene(obj, 5.0);
  const double d = obj.mesh.diameter;
  Pose gt;
  gt.R = Eigen::AngleAxisd(0.6, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  gt.t = Eigen::Vector3d(0, 0, 5.0 * d) - gt.R * ((obj.mesh.bbox_min + obj.mesh.bbox_max) * 0.5f).cast<double>();
  Pose start = gt;
  start.R = Eigen::AngleAxisd(4.0 * M_PI / 180, Eigen::Vector3d(0, 1, 0.3).normalized()).toRotationMatrix() * gt.R;
  start.t = gt.t * 1.04 + Eigen::Vector3d(0.03 * d, 0, 0);

  Rasterizer raster(ctx(), sched());
  const int mesh = raster.add_mesh(obj.mesh);
  const pipeline::ContourModel m = contour_model(raster, mesh, obj.mesh, kK);
  pipeline::ContourRefineOptions o;
  o.levels = 3;
  eval::Points pts;
  for (const auto& v : obj.mesh.positions) pts.push_back(v.cast<double>());
  const pipeline::ContourRefinement r = pipeline::refine_on_contour(scene.rgb, kK, start, m, o);
  const double before = eval::add(start, gt, pts), after = eval::add(r.pose, gt, pts);
  EXPECT_TRUE(r.kept);
  EXPECT_GT(r.steps, 3);
  EXPECT_GT(r.fit_after, r.fit_before);
  EXPECT_GT(before, 0.15 * d);
  EXPECT_LT(after, std::min(before / 2, 0.1 * d)) << "ADD " << before / d << " d -> " << after / d << " d";

  Image8 flat;
  flat.width = 640, flat.height = 480, flat.channels = 3;
  flat.pixels.assign(size_t(640) * 480 * 3, uint8_t(90));
  const pipeline::ContourRefinement none = pipeline::refine_on_contour(flat, kK, start, m, o);
  EXPECT_FALSE(none.kept);
  EXPECT_EQ(none.steps, 0);
  EXPECT_EQ(none.pose.t, start.t);

  o.levels = 0;
  const pipeline::ContourRefinement off = pipeline::refine_on_contour(scene.rgb, kK, start, m, o);
  EXPECT_EQ(off.pose.t, start.t);
  EXPECT_EQ(off.pose.R, start.R);
  o.levels = 9;
  EXPECT_THROW(pipeline::check_contour_refine_options(o), std::invalid_argument);
  pipeline::EstimatorOptions eo;
  eo.contour.levels = 2, eo.contour.search_fraction = 0;
  EXPECT_THROW(pipeline::Estimator(nets, eo), std::invalid_argument);

  // In the estimator (on by default for RGB): only RGB poses move; scores, instances and
  // poses from depth stay as they were; each estimate's pose box is its refined pose's.
  pipeline::EstimatorOptions on, off_o;
  off_o.contour.levels = 0;
  on.rgb_region_verify = off_o.rgb_region_verify = false;  // the top hypothesis alone: the refinement is the only difference
  ASSERT_GT(on.contour.levels, 0);
  const pipeline::EstimateResult a = pipeline::Estimator(nets, on).estimate(scene.rgb, kK, nullptr, obj);
  const pipeline::EstimateResult b = pipeline::Estimator(nets, off_o).estimate(scene.rgb, kK, nullptr, obj);
  const pipeline::EstimateResult ad = pipeline::Estimator(nets, on).estimate(scene.rgb, kK, &scene.depth, obj);
  const pipeline::EstimateResult bd = pipeline::Estimator(nets, off_o).estimate(scene.rgb, kK, &scene.depth, obj);
  ASSERT_FALSE(a.estimates.empty());
  ASSERT_EQ(a.estimates.size(), b.estimates.size());
  int moved = 0;
  for (size_t i = 0; i < a.estimates.size(); ++i) {
    EXPECT_DOUBLE_EQ(a.estimates[i].score, b.estimates[i].score);
    EXPECT_EQ(a.estimates[i].template_index, b.estimates[i].template_index);
    moved += !a.estimates[i].pose.t.isApprox(b.estimates[i].pose.t, 1e-9);
    EXPECT_EQ(a.estimates[i].contour_refined, !a.estimates[i].pose.t.isApprox(b.estimates[i].pose.t, 1e-9)) << "refined, so moved";
    EXPECT_FALSE(b.estimates[i].contour_refined);
    const pipeline::Estimate& e = a.estimates[i];
    EXPECT_EQ(pipeline::pose_box(obj.mesh, e.pose, kK, 640, 480), (std::array<int, 4>{e.pose_bbox[0], e.pose_bbox[1], e.pose_bbox[2], e.pose_bbox[3]}));
  }
  EXPECT_GT(moved, 0) << "no RGB pose was refined";
  ASSERT_EQ(ad.estimates.size(), bd.estimates.size());
  for (size_t i = 0; i < ad.estimates.size(); ++i) {
    EXPECT_TRUE(ad.estimates[i].pose.t.isApprox(bd.estimates[i].pose.t, 1e-12)) << "a pose from depth moved";
    EXPECT_FALSE(ad.estimates[i].contour_refined);
  }
}

// region_fits: the true pose's silhouette splits the scene's colours better than a turned or
// a shifted one; a pose out of view fits 0, and a flat image nothing. visible_box: the box of
// the silhouette's object-coloured part. In the estimator (rgb_region_verify) each RGB
// instance reports its chosen pose's fit and visible box and keeps the score it had without
// the choice (which hypothesis is chosen is judged on held-out renders, docs/results.md).
TEST_F(PipelineTest, RegionFitPrefersTheTruePoseAndFindsTheVisiblePart) {
  if (!fs::exists(kWeights) || !fs::exists(kPretrained)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, tiny_bank());
  const ObjectScene scene = tilted_scene(obj, 5.0);
  const double d = obj.mesh.diameter;
  Pose gt;
  gt.R = Eigen::AngleAxisd(0.6, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  gt.t = Eigen::Vector3d(0, 0, 5.0 * d) - gt.R * ((obj.mesh.bbox_min + obj.mesh.bbox_max) * 0.5f).cast<double>();
  Pose turned = gt, shifted = gt, behind = gt;
  turned.R = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d(0, 1, 0)).toRotationMatrix() * gt.R;
  shifted.t += Eigen::Vector3d(0.5 * d, 0, 0);
  behind.t.z() = -5.0 * d;
  Rasterizer raster(ctx(), sched());
  const int mesh = raster.add_mesh(obj.mesh);
  const pipeline::ContourModel m = contour_model(raster, mesh, obj.mesh, kK);
  const pipeline::ContourRefineOptions o;
  const std::vector<double> f = pipeline::region_fits(scene.rgb, kK, {gt, turned, shifted, behind}, m, o);
  ASSERT_EQ(f.size(), 4u);
  EXPECT_GT(f[0], 0.1) << "the true silhouette splits the colours";
  EXPECT_GT(f[0], 2 * f[1]) << "turned";
  EXPECT_GT(f[0], 2 * f[2]) << "shifted";
  EXPECT_EQ(f[3], 0.0) << "out of view";
  EXPECT_LE(f[0], std::log(2.0));
  Image8 flat;
  flat.width = 640, flat.height = 480, flat.channels = 3;
  flat.pixels.assign(size_t(640) * 480 * 3, uint8_t(90));
  for (double x : pipeline::region_fits(flat, kK, {gt, turned}, m, o)) EXPECT_NEAR(x, 0.0, 1e-12);

  // visible_box, stage 1 knowing the object's right half: the whole object's box where
  // nothing hides it; the uncovered half's where an occluder of another colour covers the
  // left one; nothing out of view or where nothing of the object is known.
  const std::array<int, 4> pb = pipeline::pose_box(obj.mesh, gt, kK, 640, 480);
  const int half = pb[0] + pb[2] / 2;
  std::vector<uint8_t> known(size_t(640) * 480, 0);  // stage 1's part: the object's right half
  for (int y = 0; y < 480; ++y)
    for (int x = half; x < 640; ++x) known[size_t(y) * 640 + x] = scene.depth[size_t(y) * 640 + x] > 0;
  const std::array<int, 4> vb = pipeline::visible_box(scene.rgb, kK, gt, m, known, o);
  const auto iou = [](const std::array<int, 4>& a, const std::array<int, 4>& b) {
    return eval::box_iou({double(a[0]), double(a[1]), double(a[2]), double(a[3])}, {double(b[0]), double(b[1]), double(b[2]), double(b[3])});
  };
  EXPECT_GT(iou(vb, pb), 0.8) << vb[0] << " " << vb[1] << " " << vb[2] << " " << vb[3] << " pose " << pb[0] << " " << pb[1] << " " << pb[2] << " " << pb[3];
  Image8 occluded = scene.rgb;
  for (int y = std::max(0, pb[1] - 10); y < std::min(480, pb[1] + pb[3] + 10); ++y)
    for (int x = std::max(0, pb[0] - 30); x < half; ++x) {
      uint8_t* c = &occluded.pixels[(size_t(y) * 640 + x) * 3];
      c[0] = 20, c[1] = 230, c[2] = 40;  // a green occluder, reaching past the object
    }
  const std::array<int, 4> vo = pipeline::visible_box(occluded, kK, gt, m, known, o);
  EXPECT_GE(vo[0], half - 4) << "the occluded half is left out";
  EXPECT_NEAR(vo[0] + vo[2], pb[0] + pb[2], 0.05 * pb[2]) << "the uncovered half is kept";
  EXPECT_EQ(pipeline::visible_box(scene.rgb, kK, behind, m, known, o), (std::array<int, 4>{0, 0, 0, 0}));
  EXPECT_EQ(pipeline::visible_box(scene.rgb, kK, gt, m, std::vector<uint8_t>(known.size(), 0), o), (std::array<int, 4>{0, 0, 0, 0}))
      << "nothing known of the object";

  pipeline::EstimatorOptions on, off_o;
  ASSERT_TRUE(on.rgb_region_verify) << "the RGB default";
  off_o.rgb_region_verify = false;
  ASSERT_GT(on.hypotheses_for(false), 1);
  const pipeline::EstimateResult a = pipeline::Estimator(nets, on).estimate(scene.rgb, kK, nullptr, obj);
  const pipeline::EstimateResult b = pipeline::Estimator(nets, off_o).estimate(scene.rgb, kK, nullptr, obj);
  ASSERT_FALSE(a.estimates.empty());
  ASSERT_EQ(a.estimates.size(), b.estimates.size());
  for (size_t i = 0; i < a.estimates.size(); ++i) {
    EXPECT_DOUBLE_EQ(a.estimates[i].score, b.estimates[i].score) << "the instance's score is the top hypothesis's";
    EXPECT_GT(a.estimates[i].region_fit, 0.0);
    EXPECT_EQ(b.estimates[i].region_fit, 0.0);
    const pipeline::Estimate& e = a.estimates[i];
    EXPECT_GT(e.visible_bbox[2], 0) << "the instance's visible box";
  }
}

// The estimator completes each stage-1 component by colour where complete_window says so
// (auto: with depth, not for RGB): the instance's pixels are its component's and the cells
// that joined, those cells stand at the seed threshold in the returned map, and on the demo
// object's scene the completed instance covers the object at least as well.
TEST_F(PipelineTest, CompletesStage1ComponentsByColourWithDepth) {
  if (!fs::exists(kWeights) || !fs::exists(kPretrained)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, tiny_bank());
  const ObjectScene scene = tilted_scene(obj, 5.0);
  pipeline::EstimatorOptions eo;
  eo.merge_gap = 0;  // an instance's pixels: its component's, then the joined cells (no fragments after them)
  EXPECT_EQ(eo.complete_window_for(false), 0.0);
  EXPECT_EQ(eo.complete_window_for(true), 1.0);
  eo.complete_window = 0;
  const pipeline::EstimateResult plain = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, &scene.depth, obj);
  eo.complete_window = -1;
  const pipeline::EstimateResult done = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, &scene.depth, obj);
  ASSERT_FALSE(plain.estimates.empty());
  ASSERT_EQ(done.estimates.size(), plain.estimates.size());
  std::vector<uint8_t> object(scene.depth.size());
  for (size_t i = 0; i < object.size(); ++i) object[i] = scene.depth[i] > 0 ? 255 : 0;
  int joined = 0;
  for (const pipeline::Estimate& d : done.estimates) {
    const auto p = std::find_if(plain.estimates.begin(), plain.estimates.end(), [&](const pipeline::Estimate& e) { return e.stage1_rank == d.stage1_rank; });
    ASSERT_NE(p, plain.estimates.end());
    EXPECT_EQ(p->stage1_completed, 0);
    EXPECT_EQ(d.stage1_pixels.size(), p->stage1_pixels.size() + size_t(d.stage1_completed));
    for (size_t j = p->stage1_pixels.size(); j < d.stage1_pixels.size(); ++j)
      EXPECT_EQ(done.mask[size_t(d.stage1_pixels[j])], eo.mask_threshold);
    joined += d.stage1_completed;
    const double iou_plain = eval::mask_iou(pipeline::instance_mask(plain, *p, 640, 480), object);
    const double iou_done = eval::mask_iou(pipeline::instance_mask(done, d, 640, 480), object);
    std::printf("rank %d: %zu stage-1 cells + %d joined, mask IoU %.3f -> %.3f\n", d.stage1_rank, p->stage1_pixels.size(), d.stage1_completed, iou_plain, iou_done);
    if (d.stage1_rank == 0) {
      EXPECT_GE(iou_done, iou_plain - 1e-9);
    }
  }
  EXPECT_GT(joined, 0) << "nothing completed: the test no longer tests completion";
  eo.complete_window = 3;
  EXPECT_THROW(pipeline::Estimator(nets, eo), std::invalid_argument);
}

// The RGB distance scale moves each template pose along its viewing ray and nothing else;
// poses found with depth stay where Kabsch put them.
TEST_F(PipelineTest, RgbDistanceScaleMovesTemplatePosesAlongTheRay) {
  if (!fs::exists(kWeights) || !fs::exists(kPretrained)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, tiny_bank());
  const ObjectScene scene = tilted_scene(obj, 5.0);
  pipeline::EstimatorOptions eo;
  eo.max_instances = 2;
  eo.contour.levels = 0;      // the scaled pose as it is (refinement would move it on)
  eo.rgb_distance_scale = 1;  // as placed (the default corrects by 1.018)
  const pipeline::EstimateResult plain = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, nullptr, obj);
  const pipeline::EstimateResult plain_d = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, &scene.depth, obj);
  eo.rgb_distance_scale = 1.05;
  const pipeline::EstimateResult scaled = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, nullptr, obj);
  const pipeline::EstimateResult scaled_d = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, &scene.depth, obj);
  ASSERT_FALSE(plain.estimates.empty());
  ASSERT_EQ(scaled.estimates.size(), plain.estimates.size());
  for (size_t i = 0; i < plain.estimates.size(); ++i) {
    const pipeline::Estimate &p = plain.estimates[i], &s = scaled.estimates[i];
    EXPECT_DOUBLE_EQ(s.score, p.score);
    EXPECT_TRUE(s.pose.R.isApprox(p.pose.R, 1e-12));
    EXPECT_TRUE(s.pose.t.isApprox(1.05 * p.pose.t, 1e-12)) << s.pose.t.transpose() << " against " << p.pose.t.transpose();
  }
  ASSERT_FALSE(plain_d.estimates.empty());
  ASSERT_EQ(scaled_d.estimates.size(), plain_d.estimates.size());
  for (size_t i = 0; i < plain_d.estimates.size(); ++i)
    EXPECT_TRUE(scaled_d.estimates[i].pose.t.isApprox(plain_d.estimates[i].pose.t, 1e-12)) << "a pose from depth moved";
  for (double bad : {0.0, 0.4, 2.5, std::nan("")}) {
    eo.rgb_distance_scale = bad;
    EXPECT_THROW(pipeline::Estimator(nets, eo), std::invalid_argument) << bad;
  }
}

// The RGB rank prior divides each instance's score by (1 + its stage-1 rank)^E and changes
// nothing else; with depth it is not applied. Every estimate's pose_bbox is its final pose's
// box (after the distance scale). Exponents outside [0, 4] are refused.
TEST_F(PipelineTest, RgbRankExponentDividesScoresByTheStage1Rank) {
  if (!fs::exists(kWeights) || !fs::exists(kPretrained)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, tiny_bank());
  const ObjectScene scene = tilted_scene(obj, 5.0);
  pipeline::EstimatorOptions eo;
  eo.max_instances = 3;
  const pipeline::EstimateResult plain = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, nullptr, obj);
  const pipeline::EstimateResult plain_d = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, &scene.depth, obj);
  eo.rgb_rank_exponent = 1;
  const pipeline::EstimateResult ranked = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, nullptr, obj);
  const pipeline::EstimateResult ranked_d = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, &scene.depth, obj);
  ASSERT_FALSE(plain.estimates.empty());
  ASSERT_EQ(ranked.estimates.size(), plain.estimates.size());
  ASSERT_TRUE(std::any_of(ranked.estimates.begin(), ranked.estimates.end(), [](const pipeline::Estimate& e) { return e.stage1_rank > 0; }))
      << "the scene gives one stage-1 component only: nothing to rank";
  for (const pipeline::Estimate& r : ranked.estimates) {
    const auto p = std::find_if(plain.estimates.begin(), plain.estimates.end(), [&](const pipeline::Estimate& e) { return e.stage1_rank == r.stage1_rank; });
    ASSERT_NE(p, plain.estimates.end());
    EXPECT_NEAR(r.score, p->score / (1 + r.stage1_rank), 1e-12);
    EXPECT_TRUE(r.pose.R.isApprox(p->pose.R, 1e-12) && r.pose.t.isApprox(p->pose.t, 1e-12)) << "the prior changes scores only";
    EXPECT_EQ(pipeline::pose_box(obj.mesh, r.pose, kK, scene.rgb.width, scene.rgb.height),
              (std::array<int, 4>{r.pose_bbox[0], r.pose_bbox[1], r.pose_bbox[2], r.pose_bbox[3]}));
  }
  ASSERT_EQ(ranked_d.estimates.size(), plain_d.estimates.size());
  for (size_t i = 0; i < plain_d.estimates.size(); ++i) EXPECT_DOUBLE_EQ(ranked_d.estimates[i].score, plain_d.estimates[i].score) << "depth: no prior";
  for (double bad : {-0.5, 4.5, std::nan("")}) {
    eo.rgb_rank_exponent = bad;
    EXPECT_THROW(pipeline::Estimator(nets, eo), std::invalid_argument) << bad;
  }
}

// rgb_final_centred places the chosen template once more, on centred cosines: every choice
// (instances, scores, templates) is the plain alignment's; only the RGB pose moves, by a
// few per cent along and across the ray at most; poses from depth do not move.
TEST_F(PipelineTest, FinalCentredPlacementMovesOnlyTheRgbPose) {
  if (!fs::exists(kWeights) || !fs::exists(kPretrained)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, tiny_bank());
  const ObjectScene scene = tilted_scene(obj, 5.0);
  pipeline::EstimatorOptions eo;
  eo.max_instances = 2;
  eo.contour.levels = 0;         // the placements as they are (refinement would move both on)
  eo.rgb_final_centred = false;  // the plain alignment's placement (the default places once more)
  const pipeline::EstimateResult plain = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, nullptr, obj);
  const pipeline::EstimateResult plain_d = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, &scene.depth, obj);
  eo.rgb_final_centred = true;
  const pipeline::EstimateResult fin = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, nullptr, obj);
  const pipeline::EstimateResult fin_d = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, &scene.depth, obj);
  ASSERT_FALSE(plain.estimates.empty());
  ASSERT_EQ(fin.estimates.size(), plain.estimates.size());
  int moved = 0;
  for (size_t i = 0; i < plain.estimates.size(); ++i) {
    const pipeline::Estimate &p = plain.estimates[i], &f = fin.estimates[i];
    EXPECT_DOUBLE_EQ(f.score, p.score);
    EXPECT_EQ(f.template_index, p.template_index);
    for (int k = 0; k < 4; ++k) EXPECT_EQ(f.bbox[k], p.bbox[k]);
    const double deg = Eigen::AngleAxisd(f.pose.R * p.pose.R.transpose()).angle() * 180 / M_PI;
    EXPECT_LT(deg, 3.0) << "the same template, turned only by the ray's change";
    EXPECT_LT((f.pose.t - p.pose.t).norm(), 0.1 * p.pose.t.norm()) << f.pose.t.transpose() << " against " << p.pose.t.transpose();
    moved += !f.pose.t.isApprox(p.pose.t, 1e-9);
  }
  EXPECT_GT(moved, 0) << "no RGB pose was placed again";
  ASSERT_EQ(fin_d.estimates.size(), plain_d.estimates.size());
  for (size_t i = 0; i < plain_d.estimates.size(); ++i)
    EXPECT_TRUE(fin_d.estimates[i].pose.t.isApprox(plain_d.estimates[i].pose.t, 1e-12)) << "a pose from depth moved";
}

TEST_F(PipelineTest, TrainedStage2VectorsOnlyWhenAskedFor) {
  if (!fs::exists(kWeights)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  pipeline::ObjectOptions oo = tiny_bank();
  oo.cache_dir = (fs::temp_directory_path() / ("osop_stage2_cache_" + std::to_string(::getpid()))).string();
  fs::remove_all(oo.cache_dir);
  oo.trained_stage2 = false;
  const pipeline::ObjectModel slim = pipeline::load_object(nets, kDemo, oo);
  EXPECT_EQ(slim.stage2.size(), 0u);
  EXPECT_GT(slim.cells.size(), 0u);
  pipeline::EstimatorOptions eo;
  eo.stage2 = pipeline::EstimatorOptions::Stage2::Trained;
  pipeline::Estimator trained(nets, eo);
  const Image8 patch{64, 64, 3, std::vector<uint8_t>(64 * 64 * 3, 128)};
  EXPECT_THROW(trained.match_templates(patch, {}, slim), std::invalid_argument);
  oo.trained_stage2 = true;
  const pipeline::ObjectModel full = pipeline::load_object(nets, kDemo, oo);
  const size_t n = full.bank.count() * nets::kStage2VectorSize;
  pipeline::ObjectOptions fresh_o = tiny_bank();  // no cache
  const pipeline::ObjectModel fresh = pipeline::load_object(nets, kDemo, fresh_o);
  const auto got = sched().download<float>(full.stage2, n), want = sched().download<float>(fresh.stage2, n);
  ASSERT_EQ(got.size(), want.size());
  for (size_t i = 0; i < n; ++i) ASSERT_NEAR(got[i], want[i], 2e-3f * (1 + std::abs(want[i]))) << i;  // f16 in the cache
  EXPECT_EQ(full.descriptor.vectors[0], slim.descriptor.vectors[0]);
  fs::remove_all(oo.cache_dir);
}

// The pretrained stage 1's descriptor grid framed by the box (ObjectOptions::stage1_grid_box,
// the command line's RGB) or by the sphere: other descriptors, and one cache serves both
// without handing either the other's (the key names the framing).
TEST_F(PipelineTest, Stage1GridFramingChangesTheDescriptorAndItsCacheKey) {
  if (!fs::exists(kWeights)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  ASSERT_EQ(nets.stage1.features(), nets::Stage1Features::Pretrained);
  pipeline::ObjectOptions oo = tiny_bank();
  oo.cache_dir = (fs::temp_directory_path() / ("osop_grid_cache_" + std::to_string(::getpid()))).string();
  fs::remove_all(oo.cache_dir);
  pipeline::ObjectOptions fresh_o = tiny_bank();  // no cache
  const pipeline::ObjectModel sphere_fresh = pipeline::load_object(nets, kDemo, fresh_o);
  fresh_o.stage1_grid_box = true;
  const pipeline::ObjectModel box_fresh = pipeline::load_object(nets, kDemo, fresh_o);
  EXPECT_NE(box_fresh.descriptor.vectors[0], sphere_fresh.descriptor.vectors[0]) << "the framing made no difference";
  oo.stage1_grid_box = false;
  (void)pipeline::load_object(nets, kDemo, oo);  // the cache now holds the sphere's
  oo.stage1_grid_box = true;
  const pipeline::ObjectModel box_cached = pipeline::load_object(nets, kDemo, oo);
  EXPECT_EQ(box_cached.descriptor.vectors[0], box_fresh.descriptor.vectors[0]) << "the box grid was given the sphere's cached descriptor";
  const pipeline::ObjectModel box_again = pipeline::load_object(nets, kDemo, oo);  // from the cache
  EXPECT_EQ(box_again.descriptor.vectors[0], box_fresh.descriptor.vectors[0]);
  fs::remove_all(oo.cache_dir);
}

// A fresh onboarding without the trained stage 2 renders its templates a chunk at a time
// for the cells (render_bank_chunk) instead of the whole bank's maps first: the cells and
// coverage are those computed from a bank that has every map, bit for bit, across chunks
// (294 templates rendered 280 a call: render chunks of 280 and 14, described 256 + 24 and 14).
TEST_F(PipelineTest, ChunkedOnboardingGivesTheWholeBanksCells) {
  if (!fs::exists(kWeights) || !fs::exists(kPretrained)) GTEST_SKIP() << "no weights or pretrained extractor";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  pipeline::ObjectOptions oo = tiny_bank();
  oo.onboard.views.views = 42, oo.onboard.views.inplane = 7;
  oo.onboard.batch = 280;
  oo.trained_stage2 = false;  // slim from the start: the chunked path
  const pipeline::ObjectModel chunked = pipeline::load_object(nets, kDemo, oo);
  oo.trained_stage2 = true;  // the whole bank's maps rendered first
  const pipeline::ObjectModel whole = pipeline::load_object(nets, kDemo, oo);
  ASSERT_EQ(chunked.bank.count(), whole.bank.count());
  ASSERT_GT(chunked.bank.count(), 256u) << "the test bank should span several chunks";
  EXPECT_FALSE(chunked.bank.has_maps());
  EXPECT_EQ(chunked.cell_coverage, whole.cell_coverage);
  const size_t n = chunked.cells.size() / 4;
  ASSERT_EQ(n, whole.cells.size() / 4);
  EXPECT_EQ(sched().download<float>(chunked.cells, n), sched().download<float>(whole.cells, n));
  // A chunk out of range is refused, naming it.
  EXPECT_THROW(chunked.rendered_chunk(nets, chunked.bank.count() - 1, 2), std::out_of_range);
  const TemplateBank one = chunked.rendered_chunk(nets, 5, 1);
  const pipeline::BankTemplate& t5 = chunked.bank_template(nets, 5);
  EXPECT_EQ(one.mask, t5.mask);
  EXPECT_EQ(one.rgb, t5.rgb.pixels);
}

// A flipped byte anywhere in a cache file (its first byte, a header field such as the
// bank's diameter at byte 60 that no staleness check reads, the middle, the last) is found
// by the file's checksum and the cache rebuilt, never used: the rebuilt object equals a
// fresh one.
TEST_F(PipelineTest, CorruptCacheIsRebuilt) {
  if (!fs::exists(kWeights)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  pipeline::ObjectOptions oo = tiny_bank();
  oo.cache_dir = (fs::temp_directory_path() / ("osop_corrupt_cache_" + std::to_string(::getpid()))).string();
  fs::remove_all(oo.cache_dir);
  const pipeline::ObjectModel fresh = pipeline::load_object(nets, kDemo, oo);
  const size_t n = fresh.bank.count() * nets::kStage2VectorSize, nc = fresh.cells.size() / 4;
  const auto want = sched().download<float>(fresh.stage2, n), want_cells = sched().download<float>(fresh.cells, nc);
  for (const char* where : {"first", "byte 60", "middle", "last"}) {
    for (const char* name : {"features.safetensors", "cells.safetensors", "templates.osopbank"}) {
      const fs::path f = fs::path(oo.cache_dir) / name;
      ASSERT_TRUE(fs::exists(f)) << f;
      const auto size = std::streamoff(fs::file_size(f));
      const std::string w = where;
      const std::streamoff at = w == "first" ? 0 : w == "byte 60" ? 60 : w == "middle" ? size / 2 : size - 1;
      std::fstream io(f, std::ios::in | std::ios::out | std::ios::binary);
      io.seekg(at);
      const char was = char(io.get());
      io.seekp(at);
      io.put(char(was ^ 0x10));
    }
    const pipeline::ObjectModel again = pipeline::load_object(nets, kDemo, oo);
    EXPECT_EQ(sched().download<float>(again.stage2, n), want) << where;
    EXPECT_EQ(sched().download<float>(again.cells, nc), want_cells) << where;
    EXPECT_EQ(again.bank.count(), fresh.bank.count()) << where;
    EXPECT_EQ(again.bank.diameter, fresh.bank.diameter) << where;
    EXPECT_EQ(again.bank.bbox_min, fresh.bank.bbox_min) << where;
  }
  fs::remove_all(oo.cache_dir);
}

TEST_F(PipelineTest, RejectsDepthOfAnotherSize) {
  if (!fs::exists(kWeights)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, tiny_bank());
  pipeline::Estimator est(nets);
  const Image8 rgb{160, 120, 3, std::vector<uint8_t>(160 * 120 * 3, 90)};
  const std::vector<float> depth(80 * 60, 500.0f);
  try {
    est.estimate(rgb, {150, 150, 80, 60}, &depth, obj);
    FAIL() << "a depth map of another size was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("depth map has 4800 pixels"), std::string::npos) << e.what();
  }
}

// An ordinary 5 MP photo (it failed before: stage 1's 'attend' kernel asked for more
// workgroups than a dispatch may have): stage 1 runs at most stage1_max_side a side.
TEST_F(PipelineTest, LargePhotoRuns) {
  if (!fs::exists(kWeights)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, tiny_bank());
  pipeline::Estimator est(nets);
  Image8 rgb{2560, 1920, 3, std::vector<uint8_t>(size_t(2560) * 1920 * 3)};
  for (size_t i = 0; i < rgb.pixels.size(); ++i) rgb.pixels[i] = uint8_t((i * 2654435761u) >> 24);
  const pipeline::EstimateResult r = est.estimate(rgb, {2000, 2000, 1280, 960}, nullptr, obj);
  EXPECT_EQ(r.mask_width, 640);
  EXPECT_EQ(r.mask_height, 480);
}

// Stage 1's input by default: the whole image (and a second pass at half) for RGB, half of
// it with depth (each measured best for its modality, docs/results.md); an explicit scale
// applies to both.
TEST_F(PipelineTest, Stage1ScaleIsTheWholeImageForRgbAndHalfWithDepth) {
  if (!fs::exists(kWeights)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, tiny_bank());
  Image8 rgb{320, 240, 3, std::vector<uint8_t>(size_t(320) * 240 * 3)};
  for (size_t i = 0; i < rgb.pixels.size(); ++i) rgb.pixels[i] = uint8_t((i * 2654435761u) >> 24);
  const std::vector<float> depth(size_t(320) * 240, 500.0f);
  const Intrinsics K{300, 300, 160, 120};
  pipeline::Estimator est(nets);
  EXPECT_EQ(est.estimate(rgb, K, nullptr, obj).mask_width, 320);
  EXPECT_EQ(est.estimate(rgb, K, &depth, obj).mask_width, 160);
  pipeline::EstimatorOptions o;
  EXPECT_EQ(o.stage1_second_scale_for(false), 0.5);  // RGB: a second pass at half, fused in
  EXPECT_EQ(o.stage1_second_scale_for(true), 0.0);   // RGB-D: the half-size pass alone
  EXPECT_EQ(o.stage1_third_scale_for(false), 0.0);  // no third pass unless asked for
  EXPECT_EQ(o.stage1_third_grows_from, 0.0);         // and then fused in as the second
  o.stage1_third_scale = -1;                         // auto: RGB at a quarter, none with depth
  EXPECT_EQ(o.stage1_third_scale_for(false), 0.25);
  EXPECT_EQ(o.stage1_third_scale_for(true), 0.0);
  o.stage1_scale = 0.25;
  EXPECT_EQ(o.stage1_second_scale_for(false), 0.0);  // a first pass at half or less: no second at half
  EXPECT_EQ(o.stage1_third_scale_for(false), 0.0);   // nor a third
  pipeline::Estimator quarter(nets, o);
  EXPECT_EQ(quarter.estimate(rgb, K, nullptr, obj).mask_width, 80);
  EXPECT_EQ(quarter.estimate(rgb, K, &depth, obj).mask_width, 80);
}

// A second stage-1 pass fuses into the first's map at the first's size: max is never
// below either pass (each checked against its own run), mean lies between them, grow is
// max with the first pass's map kept for seeding instances, frame is max with each
// instance boxed by the first pass's pixels of its component; a third pass alike.
TEST_F(PipelineTest, SecondStage1PassFusesIntoTheFirstsMap) {
  if (!fs::exists(kWeights)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, tiny_bank());
  const Intrinsics K = kK;
  const Image8 rgb = tilted_scene(obj, 4.0).rgb;
  const auto run = [&](double first, double second, pipeline::EstimatorOptions::Stage1Fuse f) {
    pipeline::EstimatorOptions o;
    o.stage1_scale = first, o.stage1_second_scale = second, o.stage1_third_scale = 0, o.stage1_fuse = f;
    return pipeline::Estimator(nets, o).estimate(rgb, K, nullptr, obj);
  };
  using F = pipeline::EstimatorOptions::Stage1Fuse;
  const auto whole = run(1.0, 0, F::Max), half = run(0.5, 0, F::Max);
  const auto fmax = run(1.0, 0.5, F::Max), fmean = run(1.0, 0.5, F::Mean), fgrow = run(1.0, 0.5, F::Grow);
  const auto fframe = run(1.0, 0.5, F::Frame);
  EXPECT_TRUE(fmax.first_pass_mask.empty());
  ASSERT_EQ(fgrow.first_pass_mask.size(), whole.mask.size());  // Grow: instances start where the first pass alone is confident
  ASSERT_EQ(fframe.first_pass_mask.size(), whole.mask.size());
  ASSERT_EQ(fgrow.mask.size(), fmax.mask.size());
  ASSERT_EQ(fmax.mask_width, whole.mask_width);
  ASSERT_EQ(fmax.mask.size(), whole.mask.size());
  const auto up = pipeline::resize_bilinear(half.mask, half.mask_width, half.mask_height, whole.mask_width, whole.mask_height);
  double differs = 0;
  for (size_t i = 0; i < whole.mask.size(); ++i) {
    ASSERT_NEAR(fmax.mask[i], std::max(whole.mask[i], up[i]), 1e-5) << i;
    ASSERT_NEAR(fmean.mask[i], 0.5f * (whole.mask[i] + up[i]), 1e-5) << i;
    ASSERT_NEAR(fgrow.mask[i], fmax.mask[i], 1e-5) << i;
    ASSERT_NEAR(fgrow.first_pass_mask[i], whole.mask[i], 1e-5) << i;
    ASSERT_NEAR(fframe.mask[i], fmax.mask[i], 1e-5) << i;
    ASSERT_NEAR(fframe.first_pass_mask[i], whole.mask[i], 1e-5) << i;
    differs = std::max(differs, double(std::abs(whole.mask[i] - up[i])));
  }
  EXPECT_GT(differs, 0.05) << "the two passes' maps should differ somewhere";
  // A third pass (EstimatorOptions::stage1_third_scale) fuses in alike: max of the three
  // maps, or their mean.
  const auto three = [&](F f) {
    pipeline::EstimatorOptions o;
    o.stage1_scale = 1.0, o.stage1_second_scale = 0.5, o.stage1_third_scale = 0.25, o.stage1_fuse = f;
    return pipeline::Estimator(nets, o).estimate(rgb, K, nullptr, obj);
  };
  const auto quarter = run(0.25, 0, F::Max), tmax = three(F::Max), tmean = three(F::Mean);
  ASSERT_EQ(tmax.mask.size(), whole.mask.size());
  const auto up4 = pipeline::resize_bilinear(quarter.mask, quarter.mask_width, quarter.mask_height, whole.mask_width, whole.mask_height);
  double third_differs = 0;
  for (size_t i = 0; i < whole.mask.size(); ++i) {
    ASSERT_NEAR(tmax.mask[i], std::max({whole.mask[i], up[i], up4[i]}), 1e-5) << i;
    ASSERT_NEAR(tmean.mask[i], (whole.mask[i] + up[i] + up4[i]) / 3.0f, 1e-5) << i;
    third_differs = std::max(third_differs, double(std::abs(tmean.mask[i] - fmean.mask[i])));
  }
  EXPECT_GT(third_differs, 0.01) << "the quarter-size pass should move the mean somewhere";
  // A third pass (at 0.75) that only grows large components keeps the two passes' map for
  // seeding and the three's maximum aside to grow through: every cell lies between the two.
  {
    pipeline::EstimatorOptions o;
    o.stage1_scale = 1.0, o.stage1_second_scale = 0.5, o.stage1_third_scale = 0.75;
    const auto t75 = pipeline::Estimator(nets, o).estimate(rgb, K, nullptr, obj);  // fused in: the three maps' maximum
    o.stage1_third_grows_from = 1;
    const auto grows = pipeline::Estimator(nets, o).estimate(rgb, K, nullptr, obj);
    ASSERT_EQ(grows.grow_mask.size(), whole.mask.size());
    ASSERT_EQ(grows.mask.size(), whole.mask.size());
    for (size_t i = 0; i < whole.mask.size(); ++i) {
      ASSERT_NEAR(grows.grow_mask[i], t75.mask[i], 1e-5) << i;
      ASSERT_GE(grows.mask[i], fmax.mask[i] - 1e-5f) << i;
      ASSERT_LE(grows.mask[i], grows.grow_mask[i] + 1e-5f) << i;
    }
    EXPECT_TRUE(fmax.grow_mask.empty() && t75.grow_mask.empty());
    // A bar above every component's side grows none: the map is the two passes' alone, though
    // the third pass raises the maximum somewhere.
    o.stage1_third_grows_from = pipeline::EstimatorOptions::kStage1ThirdGrowsFromMax;
    const auto none = pipeline::Estimator(nets, o).estimate(rgb, K, nullptr, obj);
    ASSERT_EQ(none.mask.size(), fmax.mask.size());
    double raised = 0;
    for (size_t i = 0; i < fmax.mask.size(); ++i) {
      ASSERT_NEAR(none.mask[i], fmax.mask[i], 1e-6) << i;
      raised = std::max(raised, double(t75.mask[i] - fmax.mask[i]));
    }
    EXPECT_GT(raised, 0.01) << "the third pass should raise the maximum somewhere";
    o.stage1_third_grows_from = 1, o.stage1_fuse = F::Mean;  // the grown cells take the maximum, so only max fusion has them
    EXPECT_THROW(pipeline::Estimator(nets, o), std::invalid_argument);
    o.stage1_fuse = F::Max, o.stage1_third_grows_from = -1;
    EXPECT_THROW(pipeline::Estimator(nets, o), std::invalid_argument);
  }
  // Frame: an instance's box is that of the first pass's pixels (above the grow threshold)
  // of its component, unless they are too few.
  const pipeline::EstimatorOptions d;
  const float thr = std::min(d.mask_grow_threshold, d.mask_threshold);
  const double sx = double(rgb.width) / fframe.mask_width, sy = double(rgb.height) / fframe.mask_height;
  ASSERT_FALSE(fframe.estimates.empty());
  int checked = 0, narrower = 0;
  for (const auto& e : fframe.estimates) {
    int x0 = fframe.mask_width, y0 = fframe.mask_height, x1 = -1, y1 = -1, n = 0;
    for (int i : e.stage1_pixels)
      if (whole.mask[size_t(i)] > thr) {
        const int x = i % fframe.mask_width, y = i / fframe.mask_width;
        x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y), ++n;
      }
    if (n < d.min_instance_pixels) continue;
    EXPECT_EQ(e.bbox[0], int(std::floor(x0 * sx)));
    EXPECT_EQ(e.bbox[1], int(std::floor(y0 * sy)));
    EXPECT_EQ(e.bbox[2], int(std::ceil((x1 + 1) * sx)) - e.bbox[0]);
    EXPECT_EQ(e.bbox[3], int(std::ceil((y1 + 1) * sy)) - e.bbox[1]);
    ++checked, narrower += size_t(n) < e.stage1_pixels.size();
  }
  EXPECT_GT(checked, 0);
  EXPECT_GT(narrower, 0) << "the fused components should reach beyond the first pass somewhere";
}

// RGB with the template pose (the default) has no stage-3 inliers to score by: its
// estimates must still carry a score (stage 1's confidence times the template's
// similarity), or the evaluator's choice among an object's instances is arbitrary (it
// was: every template-pose estimate scored 0).
TEST_F(PipelineTest, TemplatePoseEstimatesAreScoredBySimilarity) {
  if (!fs::exists(kWeights)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, tiny_bank());
  const Intrinsics K = kK;
  const ObjectScene scene = tilted_scene(obj, 6.0);
  using RgbPose = pipeline::EstimatorOptions::RgbPose;
  ASSERT_EQ(pipeline::EstimatorOptions{}.rgb_pose, RgbPose::Aligned);
  for (const RgbPose rp : {RgbPose::Aligned, RgbPose::Template}) {  // both template poses are scored alike
    pipeline::EstimatorOptions eo;
    eo.rgb_pose = rp;
    eo.max_instances = 3;
    pipeline::Estimator est(nets, eo);
    const pipeline::EstimateResult r = est.estimate(scene.rgb, K, nullptr, obj);
    ASSERT_FALSE(r.estimates.empty()) << "no instance found";
    for (size_t i = 0; i < r.estimates.size(); ++i) {
      const pipeline::Estimate& e = r.estimates[i];
      EXPECT_GT(e.score, 0.0) << "estimate " << i;
      EXPECT_LE(e.score, std::max(0.0, e.similarity) + 1e-9) << "estimate " << i << ": stage 1's confidence is at most 1";
      if (i > 0) {
        EXPECT_GE(r.estimates[i - 1].score, e.score) << "estimates best first";
      }
    }
  }
}

// template_view frames any rotation as the bank frames its own: given a bank template's
// rotation it gives back that template's camera and pose.
TEST_F(PipelineTest, TemplateViewOfABankRotationIsTheBanksTemplate) {
  OnboardOptions oo = tiny_bank().onboard;
  oo.views.inplane = 3;
  const Mesh mesh = load_mesh(kDemo, oo.mesh);
  const std::vector<TemplateView> views = template_views(mesh, oo.views);
  for (size_t i : {size_t(0), size_t(7), views.size() - 1}) {
    const TemplateView v = template_view(mesh, oo.views, views[i].pose.R);
    EXPECT_EQ(v.view, -1);
    EXPECT_LT((v.pose.t - views[i].pose.t).norm(), 1e-9 * views[i].pose.t.norm()) << "template " << i;
    EXPECT_NEAR(v.camera.fx, views[i].camera.fx, 1e-6 * views[i].camera.fx) << "template " << i;
    EXPECT_NEAR(v.camera.cx, views[i].camera.cx, 1e-6) << "template " << i;
    EXPECT_NEAR(v.camera.cy, views[i].camera.cy, 1e-6) << "template " << i;
  }
}

// Stage 2's view refinement: a crop that shows the object exactly at a view between the
// bank's (rendered as a template of that rotation) is matched to a bank template some
// degrees off; the local search over views rendered on demand ends nearer the true view,
// never scoring lower than where it started.
TEST_F(PipelineTest, ViewRefinementMovesTowardsAViewBetweenTheBanksTemplates) {
  if (!fs::exists(kWeights) || !fs::exists(kPretrained)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  pipeline::ObjectOptions oo = tiny_bank();
  oo.onboard.views.views = 42, oo.onboard.views.inplane = 6;  // 31 deg between views, 60 in-plane
  oo.cells_template_masked = true;
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, oo);
  const auto angle = [](const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
    return Eigen::AngleAxisd(a.transpose() * b).angle() * 180 / M_PI;
  };
  for (size_t ti : {size_t(3), size_t(100)}) {
    const Eigen::Matrix3d R_true =
        Eigen::AngleAxisd(0.14, Eigen::Vector3d(1, 2, 0.5).normalized()).toRotationMatrix() * obj.bank.views[ti].pose.R;  // 8 deg off
    const std::vector<pipeline::BankTemplate> crop = obj.render_views(nets, {template_view(obj.mesh, obj.bank.options, R_true)});
    const std::vector<float> query = nets.cells->describe({crop.front().rgb});
    size_t start = 0;  // the bank template nearest the true view
    for (size_t i = 0; i < obj.bank.count(); ++i)
      if (angle(obj.bank.views[i].pose.R, R_true) < angle(obj.bank.views[start].pose.R, R_true)) start = i;
    pipeline::ViewRefineOptions ro;
    ro.rounds = 4;
    const pipeline::RefinedView rv = pipeline::refine_view(nets, obj, query, obj.bank.views[start], ro);
    const double before = angle(obj.bank.views[start].pose.R, R_true), after = angle(rv.view.pose.R, R_true);
    EXPECT_EQ(rv.rendered, 1 + 6 * ro.rounds);
    EXPECT_GE(rv.similarity, rv.start_similarity);
    EXPECT_LT(after, before - 2.0) << "template " << ti << ": " << before << " deg before, " << after << " after";
    EXPECT_EQ(rv.maps.mask.size(), obj.bank.pixels());
  }
  pipeline::ViewRefineOptions off;  // no rounds: the start, scored
  const pipeline::RefinedView same = pipeline::refine_view(nets, obj, std::vector<float>(size_t(nets.cells->dim()), 0.0f), obj.bank.views[0], off);
  EXPECT_EQ(same.rendered, 1);
  EXPECT_EQ(same.view.pose.R, obj.bank.views[0].pose.R);
  EXPECT_THROW(pipeline::refine_view(nets, obj, std::vector<float>(3, 0.0f), obj.bank.views[0], off), std::invalid_argument);
}

// A turned crop (Crop::angle) turns its axes about its centre; framing a box in its own
// axes, an unturned one is the box's square_crop.
TEST(CropTest, TurnedCropsTurnAboutTheirCentreAndFrameTheBoxInTheirAxes) {
  const pipeline::Crop c = pipeline::square_crop(100.0, 50.0, 32.0, 64);
  pipeline::Crop t = c;
  t.angle = M_PI / 2;
  const double m = 31.5;  // the crop's centre pixel
  EXPECT_NEAR((t.to_image(m, m) - Eigen::Vector2d(100, 50)).norm(), 0.0, 1e-9);
  EXPECT_NEAR((t.centre() - c.centre()).norm(), 0.0, 1e-9);
  // One crop pixel to the right of the centre lies one crop pixel (0.5 image px) below it.
  EXPECT_NEAR((t.to_image(m + 1, m) - Eigen::Vector2d(100, 50.5)).norm(), 0.0, 1e-9);
  EXPECT_NEAR((c.to_image(m + 1, m) - Eigen::Vector2d(100.5, 50)).norm(), 0.0, 1e-9);
  for (const pipeline::Crop& k : {c, t})  // from_image inverts to_image
    EXPECT_NEAR((k.from_image(k.to_image(3.0, 60.0)) - Eigen::Vector2d(3, 60)).norm(), 0.0, 1e-9);
  // A 20 x 10 box of pixels (x 10..29, y 40..49): unturned, the box's own crop; turned a
  // quarter, the same side (its larger extent is still 20) about the same centre.
  std::vector<int> px;
  for (int y = 40; y < 50; ++y)
    for (int x = 10; x < 30; ++x) px.push_back(y * 64 + x);
  const std::vector<Eigen::Vector2d> corners = pipeline::pixel_corners(px, 64, 1.0, 1.0);
  const pipeline::Crop a = pipeline::turned_crop(corners, 0.0, 0.8, 16.0, 64), box = pipeline::square_crop(19.5, 44.5, 25.0, 64);
  EXPECT_NEAR(a.x0, box.x0, 1e-9);
  EXPECT_NEAR(a.y0, box.y0, 1e-9);
  EXPECT_NEAR(a.scale, box.scale, 1e-9);
  const pipeline::Crop q = pipeline::turned_crop(corners, M_PI / 2, 0.8, 16.0, 64);
  EXPECT_NEAR(q.scale, box.scale, 1e-9);
  EXPECT_NEAR((q.centre() - box.centre()).norm(), 0.0, 1e-9);
  // Turned by 45 deg the box's extent in the turned axes is (20 + 10) / sqrt 2.
  const pipeline::Crop d = pipeline::turned_crop(corners, M_PI / 4, 0.8, 16.0, 64);
  EXPECT_NEAR(64 / d.scale, 30 / std::sqrt(2.0) / 0.8, 1e-9);
  EXPECT_NEAR(pipeline::turned_crop(corners, 0.0, 0.8, 40.0, 64).scale, 64 / 40.0, 1e-12);  // the smallest side
  EXPECT_THROW(pipeline::turned_crop({}, 0.0, 0.8, 16.0, 64), std::invalid_argument);
}

// query_rotations 0 (the command line's default) turns the crop until the bank's in-plane
// step is the paper's 10 deg; a number given is kept whatever the bank.
TEST(EstimatorOptionsTest, AutoQueryRotationsBringTheInPlaneStepToTenDegrees) {
  pipeline::EstimatorOptions o;
  EXPECT_EQ(o.query_rotations_for(6), 1);  // the engine's default: the crop as it is
  o.query_rotations = 0;
  EXPECT_EQ(o.query_rotations_for(6), 6);
  EXPECT_EQ(o.query_rotations_for(12), 3);
  EXPECT_EQ(o.query_rotations_for(36), 1);
  EXPECT_EQ(o.query_rotations_for(72), 1);
  EXPECT_EQ(o.query_rotations_for(4), 9);
  EXPECT_EQ(o.query_rotations_for(1), 12);  // at most 12 crops
  o.query_rotations = 2;
  EXPECT_EQ(o.query_rotations_for(36), 2);
}

TEST(EstimatorOptionsTest, AutoReframingIsOneRoundExceptWhereDepthVerifies) {
  pipeline::EstimatorOptions o;
  ASSERT_EQ(o.reframe_rounds, -1);  // auto
  EXPECT_EQ(o.reframe_rounds_for(false), 1);
  EXPECT_EQ(o.reframe_rounds_for(true), 1);  // one Kabsch hypothesis, unverified
  o.hypotheses = 25;
  EXPECT_EQ(o.reframe_rounds_for(true), 0);
  EXPECT_EQ(o.reframe_rounds_for(false), 1);  // RGB hypotheses are no depth verification
  o.hypotheses = 1, o.icp = true;
  EXPECT_EQ(o.reframe_rounds_for(true), 0);
  o.reframe_rounds = 2;
  EXPECT_EQ(o.reframe_rounds_for(true), 2);
  EXPECT_EQ(o.reframe_rounds_for(false), 2);
  o.reframe_rounds = -2;
  EXPECT_THROW(o.reframe_rounds_for(false), std::invalid_argument);
}

// An instance's score: stage 1 x fit (x colour^w), and for RGB the rank prior where set:
// the second component of an image scores 1 / sqrt 2 of the first at exponent 0.5; with
// depth, or at the default exponent 0, the rank changes nothing.
TEST(EstimatorOptionsTest, RgbInstanceScoresFallWithTheirStage1Rank) {
  pipeline::EstimatorOptions o;
  EXPECT_DOUBLE_EQ(pipeline::instance_score(o, 0.8, 0.5, 0.3, 2, false), 0.4);  // off by default
  o.rgb_rank_exponent = 0.5;
  EXPECT_DOUBLE_EQ(pipeline::instance_score(o, 0.8, 0.5, 0.3, 0, false), 0.4);
  EXPECT_DOUBLE_EQ(pipeline::instance_score(o, 0.8, 0.5, 0.3, 1, false), 0.4 / std::sqrt(2.0));
  EXPECT_DOUBLE_EQ(pipeline::instance_score(o, 0.8, 0.5, 0.3, 3, false), 0.2);
  EXPECT_DOUBLE_EQ(pipeline::instance_score(o, 0.8, 0.5, 0.3, 3, true), 0.4);  // depth: no prior
  o.colour_weight = 2;
  EXPECT_NEAR(pipeline::instance_score(o, 0.8, 0.5, 0.3, 0, true), 0.4 * 0.09, 1e-12);
  o.rgb_rank_exponent = 0;
  EXPECT_NEAR(pipeline::instance_score(o, 0.8, 0.5, 0.3, 2, false), 0.4 * 0.09, 1e-12);
}

// Stage 2's turned crops (EstimatorOptions::query_rotations): an object spun about the
// optical axis halfway between two of the bank's in-plane rotations (60 deg apart) is
// matched 30 deg off by the crop as it is, and within a few degrees by the crops turned in
// 10-deg steps; the template pose through the winning turned crop agrees with
// in_plane_turn (the conventions of Crop::angle, template_pose and the estimate's rotation).
TEST_F(PipelineTest, TurnedCropsFindAnInPlaneRotationBetweenTheBanksTemplates) {
  if (!fs::exists(kWeights) || !fs::exists(kPretrained)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, turned_bank());
  const auto angle = [](const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) { return Eigen::AngleAxisd(a.transpose() * b).angle() * 180 / M_PI; };
  const Eigen::Vector3d c = ((obj.mesh.bbox_min + obj.mesh.bbox_max) * 0.5f).cast<double>();
  Rasterizer raster(ctx(), sched());
  const int mesh = raster.add_mesh(obj.mesh);
  for (size_t ti : {size_t(3), size_t(100)}) {
    Pose gt;
    gt.R = pipeline::in_plane_turn(M_PI / 6, obj.bank.views[ti].pose.R);
    gt.t = Eigen::Vector3d(0, 0, 5.0 * obj.mesh.diameter) - gt.R * c;
    std::mt19937_64 rng(7);
    const ObjectScene scene = render_object_scene(raster, mesh, kK, gt, 640, 480, rng);
    std::vector<int> px;
    std::vector<float> visible(scene.depth.size(), 0.0f);
    for (size_t p = 0; p < scene.depth.size(); ++p)
      if (scene.depth[p] > 0) px.push_back(int(p)), visible[p] = 1;
    ASSERT_GT(px.size(), 400u);
    const std::vector<Eigen::Vector2d> corners = pipeline::pixel_corners(px, 640, 1.0, 1.0);
    double error[2] = {0, 0}, estimated[2] = {0, 0};
    for (int q : {1, 6}) {
      pipeline::EstimatorOptions eo;
      eo.query_rotations = q;
      eo.reframe_rounds = 0;  // stage 1's crops, as they are turned
      pipeline::Estimator est(nets, eo);
      const std::vector<double> angles = est.query_angles(obj);
      ASSERT_EQ(angles.size(), size_t(q));
      EXPECT_NEAR(angles.back(), (q - 1) * M_PI / 3 / q, 1e-12);
      double best = -1e30, best_angle = 0;
      size_t top = 0;
      pipeline::Crop best_crop;
      std::vector<Image8> patches;
      std::vector<std::vector<float>> masks, one_by_one;
      for (double a : angles) {
        const pipeline::Crop crop = pipeline::turned_crop(corners, a, 0.8, 16.0, 64);
        patches.push_back(pipeline::sample_crop(scene.rgb, crop)), masks.push_back(pipeline::sample_crop(visible, 640, 480, crop));
        const std::vector<float> sim = est.match_templates(patches.back(), masks.back(), obj).similarities;
        const size_t t = size_t(std::max_element(sim.begin(), sim.end()) - sim.begin());
        if (sim[t] > best) best = sim[t], top = t, best_angle = a, best_crop = crop;
        one_by_one.push_back(sim);
      }
      // The estimator scores its turned crops in one batch: the same similarities.
      const std::vector<std::vector<float>> batched = est.cell_similarities(patches, masks, obj);
      ASSERT_EQ(batched.size(), one_by_one.size());
      for (size_t k = 0; k < batched.size(); ++k)
        for (size_t i = 0; i < batched[k].size(); i += 37) ASSERT_NEAR(batched[k][i], one_by_one[k][i], 1e-5) << "crop " << k << ", template " << i;
      // And the estimator itself on stage 1's crop (its mask less exact than the GT's): nearer
      // with turned crops than without.
      const pipeline::EstimateResult r = est.estimate(scene.rgb, kK, nullptr, obj);
      ASSERT_FALSE(r.estimates.empty());
      estimated[q > 1] = angle(r.estimates.front().template_rotation, gt.R);
      if (q > 1) {  // it turns stage 1's crop as far as the GT crop's best turn
        EXPECT_NEAR(r.estimates.front().crop.angle, best_angle, 1e-9) << "template " << ti;
      }
      // instance_crop cuts an estimate's crop again (eval-stages' per-factor rows), at any turn.
      const pipeline::Estimate& f = r.estimates.front();
      const pipeline::Estimator::InstanceCrop again = est.instance_crop(scene.rgb, r, f, f.crop.angle);
      EXPECT_NEAR((again.crop.centre() - f.crop.centre()).norm(), 0.0, 1e-9);
      EXPECT_DOUBLE_EQ(again.crop.scale, f.crop.scale);
      EXPECT_EQ(again.mask, f.crop_mask);
      error[q > 1] = angle(pipeline::in_plane_turn(best_angle, obj.bank.views[top].pose.R), gt.R);
      if (q > 1) {
        const pose::PoseResult r = pipeline::template_pose(obj.bank_template(nets, top), best_crop, kK);
        ASSERT_TRUE(r.ok) << r.reason;
        EXPECT_LT(angle(r.pose.R, pipeline::in_plane_turn(best_angle, obj.bank.views[top].pose.R)), 3.0) << "template " << ti;
      }
    }
    EXPECT_GT(error[0], 20.0) << "template " << ti << ": the unturned crop should miss by about half a step";
    EXPECT_LT(error[1], 10.0) << "template " << ti << ": turned crops " << error[1] << " deg, unturned " << error[0];
    EXPECT_LT(estimated[1], estimated[0] - 5.0) << "template " << ti << ": the estimator with turned crops " << estimated[1] << " deg, without " << estimated[0];
  }
}

// Stage 2's template carried into a crop (pipeline::template_pose): a crop whose camera is
// the template's gives back the template's own pose, wherever the crop lies in the image
// and at whatever image scale.
TEST_F(PipelineTest, TemplatePoseInACropWithTheTemplatesCameraIsTheTemplatesPose) {
  OnboardOptions oo = tiny_bank().onboard;
  const TemplateBank bank = onboard(ctx(), sched(), kDemo, oo);
  for (int ti : {0, 5, 11}) {
    const TemplateView& v = bank.views[size_t(ti)];
    const Intrinsics& C = v.camera;
    for (const auto& [x0, y0, scale] : {std::tuple{0.0, 0.0, 1.0}, std::tuple{100.0, 37.0, 0.5}, std::tuple{12.5, 3.0, 0.25}}) {
      pipeline::Crop crop;
      crop.x0 = x0, crop.y0 = y0, crop.scale = scale, crop.size = oo.views.size;
      // The image camera whose crop camera (Crop::camera) is the template's.
      const Intrinsics K{C.fx / scale, C.fy / scale, (C.cx + 0.5) / scale - 0.5 + x0, (C.cy + 0.5) / scale - 0.5 + y0};
      const Intrinsics back = crop.camera(K);
      ASSERT_NEAR(back.fx, C.fx, 1e-9);
      ASSERT_NEAR(back.cx, C.cx, 1e-9);
      ASSERT_NEAR(back.cy, C.cy, 1e-9);
      const pose::PoseResult r = pipeline::template_pose(bank, ti, crop, K);
      ASSERT_TRUE(r.ok) << r.reason;
      const double rot = Eigen::AngleAxisd(r.pose.R.transpose() * v.pose.R).angle() * 180 / M_PI;
      EXPECT_LT(rot, 0.2) << "template " << ti << ", crop scale " << scale;
      EXPECT_LT((r.pose.t - v.pose.t).norm(), 0.002 * v.pose.t.norm()) << "template " << ti << ", crop scale " << scale;
      // Through an alignment: the identity changes nothing; crop cells meeting template
      // cells 1.25x as far from the centre mean the object looks 1/1.25 the size: as far
      // again by a quarter, turned alike.
      const nets::GridAlignment same{1.0, 0.0, 0.0, 1.0}, smaller{1.25, 0.0, 0.0, 1.0};
      const pose::PoseResult a = pipeline::template_pose(bank, ti, crop, K, &same), b = pipeline::template_pose(bank, ti, crop, K, &smaller);
      ASSERT_TRUE(a.ok && b.ok);
      EXPECT_LT((a.pose.t - r.pose.t).norm(), 1e-6 * v.pose.t.norm());
      EXPECT_NEAR(b.pose.t.z() / v.pose.t.z(), 1.25, 0.03) << "template " << ti << ", crop scale " << scale;
      EXPECT_LT(Eigen::AngleAxisd(b.pose.R.transpose() * v.pose.R).angle() * 180 / M_PI, 2.0) << "template " << ti;
    }
  }
  EXPECT_THROW(pipeline::template_pose(bank, int(bank.count()), pipeline::Crop{}, bank.views[0].camera), std::out_of_range);
}

// pose_crop frames a pose as the bank frames its templates: in an image whose crop camera
// for (x0, y0, scale) is a template's camera, the template's own pose gives back that crop;
// a model behind the camera gives none.
TEST_F(PipelineTest, PoseCropOfATemplatesPoseIsItsCrop) {
  const pipeline::ObjectOptions oo = tiny_bank();
  const Mesh mesh = load_mesh(kDemo, oo.onboard.mesh);
  const TemplateBank bank = onboard_views(mesh, kDemo, oo.onboard);
  ASSERT_EQ(bank.options.framing, TemplateViewOptions::Framing::BoundingBox);
  for (int ti : {0, 5, 11}) {
    const TemplateView& v = bank.views[size_t(ti)];
    const Intrinsics& C = v.camera;
    for (const auto& [x0, y0, scale] : {std::tuple{0.0, 0.0, 1.0}, std::tuple{100.0, 37.0, 0.5}, std::tuple{12.5, 3.0, 0.25}}) {
      const Intrinsics K{C.fx / scale, C.fy / scale, (C.cx + 0.5) / scale - 0.5 + x0, (C.cy + 0.5) / scale - 0.5 + y0};
      const std::optional<pipeline::Crop> c = pipeline::pose_crop(mesh, v.pose, K, 0.0, bank.options.crop_fill, 1.0, 64, 1 << 30);
      ASSERT_TRUE(c.has_value());
      EXPECT_NEAR(c->x0, x0, 0.01 / scale) << "template " << ti << ", scale " << scale;
      EXPECT_NEAR(c->y0, y0, 0.01 / scale) << "template " << ti << ", scale " << scale;
      EXPECT_NEAR(c->scale, scale, 1e-4 * scale) << "template " << ti;
      EXPECT_EQ(c->size, 64);
      // Turned, it frames the same object about the same centre in its own axes.
      const std::optional<pipeline::Crop> t = pipeline::pose_crop(mesh, v.pose, K, 0.5, bank.options.crop_fill, 1.0, 64, 1 << 30);
      ASSERT_TRUE(t.has_value());
      EXPECT_DOUBLE_EQ(t->angle, 0.5);
      EXPECT_LT((t->centre() - c->centre()).norm(), 0.25 * 64 / scale) << "template " << ti;
    }
  }
  Pose behind = bank.views[0].pose;
  behind.t.z() = -behind.t.z();
  EXPECT_FALSE(pipeline::pose_crop(mesh, behind, bank.views[0].camera, 0.0, 0.8, 1.0, 64).has_value());
}

// pose_box: the pixels the projected vertices fall in (pixel j spans [j - 0.5, j + 0.5)),
// from the first to the last, clipped to the image; nothing for a model with any vertex
// behind the camera, or wholly off the image.
TEST(PoseBoxTest, ProjectsTheVerticesAndClipsToTheImage) {
  Mesh m;
  for (float x : {-10.f, 10.f})
    for (float y : {-20.f, 20.f})
      for (float z : {-5.f, 5.f}) m.positions.emplace_back(x, y, z);
  const Intrinsics K{500, 500, 320, 240};
  const auto box = [&](double tx, double ty, double tz) {
    Pose p;
    p.t = Eigen::Vector3d(tx, ty, tz);
    return pipeline::pose_box(m, p, K, 640, 480);
  };
  using B = std::array<int, 4>;
  // x in 320 +- 10 * 500 / 995 = [314.97, 325.03]: pixels 315 .. 325; y in [229.95, 250.05]: 230 .. 250.
  EXPECT_EQ(box(0, 0, 1000), (B{315, 230, 11, 21}));
  // The centre at x = 0: the right edge x = 10 at z = 1005, 320 + 500 * -630 / 1005 = 6.57, pixel 7.
  EXPECT_EQ(box(-640, 0, 1000), (B{0, 230, 8, 21}));
  // The centre at x = 640: the left edge 320 + 500 * 630 / 1005 = 633.43, pixel 633, to the last column.
  EXPECT_EQ(box(640, 0, 1000), (B{633, 230, 7, 21}));
  // The centre at y = 480: the top edge 240 + 500 * 460 / 1005 = 468.86, pixel 469, to the last row.
  EXPECT_EQ(box(0, 480, 1000), (B{315, 469, 11, 11}));
  EXPECT_EQ(box(5000, 0, 1000), (B{0, 0, 0, 0}));   // wholly right of the image
  EXPECT_EQ(box(0, 0, -1000), (B{0, 0, 0, 0}));     // behind the camera
  m.positions.emplace_back(0.f, 0.f, -1500.f);      // one vertex behind it, the rest in view
  EXPECT_EQ(box(0, 0, 1000), (B{0, 0, 0, 0}));
  EXPECT_EQ(pipeline::pose_box(Mesh{}, Pose{}, K, 640, 480), (B{0, 0, 0, 0}));  // no vertex
}

// Reframing keeps a new crop's pose only where its fit beats the first crop's: every
// instance scores at least as well with it as without, RGB and RGB-D, and where it changed
// an instance's crop, the new one is not stage 1's.
TEST_F(PipelineTest, ReframingKeepsAPoseOnlyWhereItsFitIsBetter) {
  if (!fs::exists(kWeights) || !fs::exists(kPretrained)) GTEST_SKIP() << "no weights";
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  const pipeline::ObjectModel obj = pipeline::load_object(nets, kDemo, turned_bank());
  const ObjectScene scene = tilted_scene(obj, 5.0);
  int changed = 0;
  for (const bool with_depth : {false, true}) {
    pipeline::EstimatorOptions eo;
    eo.max_instances = 3;
    eo.reframe_rounds = 0;
    const pipeline::EstimateResult plain = pipeline::Estimator(nets, eo).estimate(scene.rgb, kK, with_depth ? &scene.depth : nullptr, obj);
    eo.reframe_rounds = 2;
    pipeline::Estimator est(nets, eo);
    const pipeline::EstimateResult again = est.estimate(scene.rgb, kK, with_depth ? &scene.depth : nullptr, obj);
    ASSERT_FALSE(plain.estimates.empty());
    ASSERT_EQ(again.estimates.size(), plain.estimates.size()) << "reframing finds the same instances";
    for (const pipeline::Estimate& a : again.estimates) {
      const auto p = std::find_if(plain.estimates.begin(), plain.estimates.end(), [&](const pipeline::Estimate& e) { return e.stage1_rank == a.stage1_rank; });
      ASSERT_NE(p, plain.estimates.end());
      EXPECT_GE(a.score, p->score - 1e-9) << (with_depth ? "RGB-D" : "RGB") << ", stage-1 component " << a.stage1_rank;
      const pipeline::Estimator::InstanceCrop first = est.instance_crop(scene.rgb, again, a, a.crop.angle);
      if ((first.crop.centre() - a.crop.centre()).norm() > 1e-6 || std::abs(first.crop.scale - a.crop.scale) > 1e-9) {
        ++changed;
        EXPECT_GT(a.score, p->score) << "a crop replaced without a better fit";
      }
    }
  }
  EXPECT_GE(changed, 1) << "no instance was reframed: the case tests nothing";
}

TEST_F(PipelineTest, FeatureCacheFollowsTheTemplatesFraming) {
  // A bank rebuilt with another framing has the same template count but other images:
  // the cached stage-2 vectors and cells must be recomputed, not reused.
  if (!fs::exists(kWeights) || !fs::exists(kPretrained)) GTEST_SKIP() << "no weights";
  const fs::path dir = fs::temp_directory_path() / ("osop_framing_cache_" + std::to_string(::getpid()));
  pipeline::Networks nets(ctx(), sched(), kWeights, kPretrained);
  pipeline::ObjectOptions oo = tiny_bank();
  oo.cache_dir = dir.string();
  const auto vectors = [&](const pipeline::ObjectModel& o) {
    return std::make_pair(sched().download<float>(o.stage2, o.bank.count() * nets::kStage2VectorSize),
                          sched().download<float>(o.cells, o.bank.count() * size_t(nets.cells->dim())));
  };
  const auto fresh = [&](TemplateViewOptions::Framing f) {  // computed without a cache
    pipeline::ObjectOptions no_cache = oo;
    no_cache.cache_dir.clear(), no_cache.onboard.views.framing = f;
    return vectors(pipeline::load_object(nets, kDemo, no_cache));
  };
  oo.onboard.views.framing = TemplateViewOptions::Framing::BoundingBox;
  const auto bbox = vectors(pipeline::load_object(nets, kDemo, oo));
  oo.onboard.views.framing = TemplateViewOptions::Framing::Sphere;  // same cache folder
  const auto sphere = vectors(pipeline::load_object(nets, kDemo, oo));
  EXPECT_NE(bbox.first, sphere.first);
  const auto want = fresh(TemplateViewOptions::Framing::Sphere);
  ASSERT_EQ(sphere.first.size(), want.first.size());
  double e2 = 0, ec = 0;  // the cache stores f16
  for (size_t i = 0; i < want.first.size(); ++i) e2 = std::max(e2, double(std::abs(sphere.first[i] - want.first[i])));
  for (size_t i = 0; i < want.second.size(); ++i) ec = std::max(ec, double(std::abs(sphere.second[i] - want.second[i])));
  EXPECT_LT(e2, 2e-3);
  EXPECT_LT(ec, 2e-3);
  fs::remove_all(dir);
}

TEST_F(PipelineTest, CorruptWeightFileIsRejected) {
  const fs::path dir = fs::temp_directory_path() / ("osop_pipeline_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string bad = (dir / "weights.safetensors").string();
  {
    std::ofstream f(bad, std::ios::binary);
    f << "not a weight file";
  }
  EXPECT_THROW(pipeline::Networks(ctx(), sched(), bad), std::exception);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace osop::test
