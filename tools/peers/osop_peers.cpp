// osop-peers: the classical one-shot peers of osop on a BOP split, written as BOP results
// CSVs that `osop eval` scores like osop's own (the same split runner as `osop run-bop`).
//   osop-peers linemod --dataset D --out lm.csv [--depth]     LINE-MOD (RGB: gradients only)
//   osop-peers ppf     --dataset D --out ppf.csv --depth      PPF + ICP (needs depth)
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>

#include "io/bop.hpp"
#include "io/bop_split.hpp"
#include "peers/linemod_peer.hpp"
#include "peers/ppf_peer.hpp"
#include "render/mesh.hpp"
#include "render/rasterizer.hpp"
#include "split_options.hpp"
#include "vk/context.hpp"
#include "vk/scheduler.hpp"

namespace fs = std::filesystem;
using namespace osop;

int main(int argc, char** argv) {
  CLI::App app{"osop-peers: OpenCV's LINE-MOD and PPF on a BOP split, for comparison with osop"};
  app.require_subcommand(1);
  bop::SplitRunOptions so;
  std::string cache;
  peers::LinemodOptions lo;
  peers::PpfOptions po;
  CLI::App* lm = app.add_subcommand("linemod", "cv::linemod with templates rendered by osop");
  cli::add_split_options(lm, so);
  lm->add_flag("--depth", so.depth, "RGB-D: gradients + surface normals, depth-corrected translation, ICP");
  lm->add_option("--views", lo.views, "template viewpoints")->capture_default_str();
  lm->add_option("--inplane", lo.inplane, "in-plane rotations per viewpoint")->capture_default_str();
  lm->add_option("--distances", lo.distances_mm, "template distances in mm (default: 550 900 1250)");
  lm->add_option("--threshold", lo.threshold, "LINE-MOD similarity threshold (percent)")->capture_default_str();
  lm->add_option("--cache", cache, "template cache folder (default: OUT's folder / linemod-cache)");
  CLI::App* ppf = app.add_subcommand("ppf", "cv::ppf_match_3d (Drost PPF) + ICP on the depth maps");
  cli::add_split_options(ppf, so);
  ppf->add_option("--model-sampling", po.model_sampling, "model sampling step / diameter")->capture_default_str();
  ppf->add_option("--scene-distance", po.scene_distance, "scene sampling distance / diameter")->capture_default_str();
  ppf->add_option("--scene-stride", po.scene_stride, "depth pixels between scene points")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  std::setvbuf(stdout, nullptr, _IOLBF, 0);  // progress lines as they happen, also into a pipe
  try {
    const bool is_lm = lm->parsed();
    if (!is_lm) so.depth = true;
    lo.depth = so.depth;
    so.name = is_lm ? "linemod" : "ppf";
    if (cache.empty()) cache = (fs::path(so.out).parent_path() / "linemod-cache").string();
    const bop::DatasetCamera cam = bop::load_camera((fs::path(so.dataset) / "camera.json").string());
    vk::Context ctx;
    vk::Scheduler sched(ctx);
    Rasterizer raster(ctx, sched);
    std::map<int, Mesh> meshes;
    std::map<int, std::unique_ptr<peers::LinemodPeer>> lms;
    std::map<int, std::unique_ptr<peers::PpfPeer>> ppfs;
    bop::run_split(so, [&](const bop::SplitImage& img) {
      std::vector<bop::Detection> out;
      for (int id : img.obj_ids) {
        if (!meshes.count(id)) meshes[id] = load_mesh(bop::model_path(so.dataset, id));
        std::vector<bop::Detection> d;
        if (is_lm) {
          if (!lms.count(id)) {
            const std::string file = (fs::path(cache) / ("obj_" + bop::id6(id) + (lo.depth ? "_rgbd" : "_rgb") + ".yml.gz")).string();
            lms[id] = std::make_unique<peers::LinemodPeer>(raster, meshes[id], id, cam.K.fx, lo, file);
            std::printf("object %d: %zu LINE-MOD templates ready in %.1f s\n", id, lms[id]->templates(), lms[id]->onboard_seconds);
          }
          d = lms[id]->estimate(img);
        } else {
          if (!ppfs.count(id)) {
            ppfs[id] = std::make_unique<peers::PpfPeer>(meshes[id], id, po);
            std::printf("object %d: PPF model trained in %.1f s\n", id, ppfs[id]->train_seconds);
          }
          d = ppfs[id]->estimate(img);
        }
        out.insert(out.end(), d.begin(), d.end());
      }
      return out;
    });
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "osop-peers: %s\n", e.what());
    return 1;
  }
}
