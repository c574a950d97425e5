// The smallest use of osop's C++ API: onboard a model, estimate its poses in one image.
//   osop-example MODEL.ply IMAGE.png fx fy cx cy [VIEWS INPLANE]
// Build: part of the default build, or on its own against an installed osop
// (tools/examples/CMakeLists.txt: find_package(osop), link osop::osop).
#include <cstdio>
#include <cstdlib>

#include "io/image.hpp"
#include "pipeline/estimator.hpp"
#include "vk/context.hpp"
#include "vk/scheduler.hpp"

int main(int argc, char** argv) {
  if (argc != 7 && argc != 9) {
    std::fprintf(stderr, "usage: %s MODEL IMAGE fx fy cx cy [VIEWS INPLANE]\n", argv[0]);
    return 2;
  }
  try {
    osop::vk::Context ctx;                 // lavapipe or a GPU (OSOP_DEVICE picks one)
    osop::vk::Scheduler sched(ctx);
    // The trained networks and the pretrained extractor (stage 2's cells).
    osop::pipeline::Networks nets(ctx, sched, OSOP_ASSETS "/weights/osop.safetensors",
                                  OSOP_ASSETS "/pretrained/mobilenet_v2_imagenet.safetensors");
    osop::pipeline::ObjectOptions oo;      // templates: 2,562 views x 6 in-plane (osop's default) unless given
    oo.onboard.views.views = argc == 9 ? std::atoi(argv[7]) : 2562;
    oo.onboard.views.inplane = argc == 9 ? std::atoi(argv[8]) : 6;
    oo.onboard.views.size = 64;
    oo.cache_dir = std::string(argv[1]) + ".osop";  // onboarding is cached
    const osop::pipeline::ObjectModel object = osop::pipeline::load_object(nets, argv[1], oo);
    osop::pipeline::EstimatorOptions eo;   // hypotheses, ICP, ...
    eo.query_rotations = 0;                // stage 2 turns the crop until the in-plane step is 10 deg, as osop estimate does
    osop::pipeline::Estimator estimator(nets, eo);
    const osop::Image8 rgb = osop::read_image8(argv[2], 3);
    const osop::Intrinsics K{std::atof(argv[3]), std::atof(argv[4]), std::atof(argv[5]), std::atof(argv[6])};
    for (const auto& e : estimator.estimate(rgb, K, /*depth_mm=*/nullptr, object).estimates)
      std::printf("score %.3f  t = %.1f %.1f %.1f mm\n", e.score, e.pose.t.x(), e.pose.t.y(), e.pose.t.z());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "osop-example: %s\n", e.what());
    return 1;
  }
}
