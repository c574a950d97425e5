// BOP dataset JSON (io/bop.cpp): the first byte picks the reader, the rest is the file.
// 0 models_info.json, 1 camera.json, 2 test_targets_bop19.json, 3 a scene folder whose
// scene_gt.json, scene_camera.json and scene_gt_info.json all hold the bytes.
#include <filesystem>

#include "fuzz_input.hpp"
#include "io/bop.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const int reader = data[0] % 4;
  ++data, --size;
  namespace bop = osop::bop;
  switch (reader) {
    case 0: {
      const std::string p = osop::fuzz::write_input(data, size, "models_info.json");
      osop::fuzz::refuse_or_read([&] { bop::load_models_info(p); });
      break;
    }
    case 1: {
      const std::string p = osop::fuzz::write_input(data, size, "camera.json");
      osop::fuzz::refuse_or_read([&] { bop::load_camera(p); });
      break;
    }
    case 2: {
      const std::string p = osop::fuzz::write_input(data, size, "test_targets_bop19.json");
      osop::fuzz::refuse_or_read([&] { bop::load_targets(p); });
      break;
    }
    default: {
      std::string dir;
      for (const char* name : {"scene_gt.json", "scene_camera.json", "scene_gt_info.json"}) {
        std::filesystem::path p = osop::fuzz::write_input(data, size, name);
        dir = p.parent_path().string();
      }
      osop::fuzz::refuse_or_read([&] { bop::load_scene(dir, 1); });
    }
  }
  return 0;
}
