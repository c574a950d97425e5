// Writes the fuzzers' seed corpus: one folder per harness under the given directory, each
// with small valid files made by osop's own writers (so the seeds follow the current
// formats) and a few hand-written ones, including the hostile inputs of issue 14.
//   make_seeds DIR
#include <tiny_gltf.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "io/bop.hpp"
#include "io/image.hpp"
#include "nn/safetensors.hpp"
#include "render/mesh.hpp"
#include "render/template_bank.hpp"
#include "../jpeg_samples.hpp"
#include "../mesh_samples.hpp"
#include "../tflite_tiny_model.hpp"

namespace fs = std::filesystem;
using namespace osop;

namespace {

fs::path g_root;

fs::path seed(const std::string& harness, const std::string& name) {
  fs::create_directories(g_root / harness);
  return g_root / harness / name;
}
void text(const std::string& harness, const std::string& name, const std::string& bytes) {
  std::ofstream(seed(harness, name), std::ios::binary) << bytes;
}

Mesh cube() {
  Mesh m;
  for (int i = 0; i < 8; ++i) {
    m.positions.emplace_back(i & 1 ? 10.f : -10.f, i & 2 ? 10.f : -10.f, i & 4 ? 10.f : -10.f);
    m.colors.emplace_back((i & 1) * 1.f, (i >> 1 & 1) * 1.f, 0.5f);
    m.uvs.emplace_back((i & 1) * 1.f, (i >> 1 & 1) * 1.f);
  }
  const int f[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                        {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  for (const auto& t : f) m.faces.emplace_back(t[0], t[1], t[2]);
  m.texture = {4, 4, 3, std::vector<uint8_t>(48, 200)};
  finalize_mesh(m);
  return m;
}

void mesh_files() {
  Mesh m = cube();
  write_ply(seed("ply", "cube.ply").string(), m);
  text("ply", "triangle_ascii.ply", std::string(test::kPlyHeader) + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  text("ply", "textured_ascii.ply",
       "ply\nformat ascii 1.0\ncomment TextureFile tex.png\nelement vertex 3\nproperty float x\nproperty float y\n"
       "property float z\nproperty float texture_u\nproperty float texture_v\nelement face 1\n"
       "property list uchar int vertex_indices\nend_header\n0 0 0 0 0\n1 0 0 1 0\n0 1 0 0 1\n3 0 1 2\n");
  text("ply", "hugelist.ply", std::string(test::kPlyHeader) + "0 0 0\n1 0 0\n0 1 0\n2000000000 0 1 2\n");
  write_obj(seed("obj", "cube.obj").string(), m);
  text("obj", "quads.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n"
                           "f 1/1/1 2/2/1 3/3/1 4/4/1\nf -4 -3 -2\n");
  // glTF: one triangle under a node with a transform, as JSON and as GLB; and a node that
  // is its own child (a stack overflow before).
  const tinygltf::Model g = test::triangle_gltf();
  tinygltf::TinyGLTF w;
  tinygltf::Model copy = g;
  w.WriteGltfSceneToFile(&copy, seed("gltf", "triangle.gltf").string(), true, true, true, false);
  copy = g;
  w.WriteGltfSceneToFile(&copy, seed("gltf", "triangle.glb").string(), true, true, false, true);
  copy = g;
  copy.nodes[0].children = {0};
  w.WriteGltfSceneToFile(&copy, seed("gltf", "cycle.gltf").string(), true, true, true, false);
}

void image_files() {
  Image8 rgb{8, 6, 3, std::vector<uint8_t>(8 * 6 * 3)};
  for (size_t i = 0; i < rgb.pixels.size(); ++i) rgb.pixels[i] = uint8_t(i * 7);
  write_image8(seed("image", "rgb.png").string(), rgb);
  write_image8(seed("image", "rgb.jpg").string(), rgb);
  // The same JPEG with an Exif segment (APP1) after SOI: the metadata path.
  test::write_jpeg_with_segment(seed("image", "rgb.jpg"), seed("image", "rgb_exif.jpg"), 0xE1, test::kExifPayload);
  Image8 grey{5, 5, 1, std::vector<uint8_t>(25, 90)};
  write_image8(seed("image", "grey.png").string(), grey);
  std::vector<uint16_t> depth(7 * 4);
  for (size_t i = 0; i < depth.size(); ++i) depth[i] = uint16_t(400 + 13 * i);
  write_image16(seed("image", "depth16.png").string(), 7, 4, depth);
}

void weight_files() {
  nn::WeightFile w;
  w.put("conv.weight", {2, 3}, {1, 2, 3, 4, 5, 6});
  w.put("conv.bias", {2}, {0.5f, -0.25f}, true);
  w.metadata()["format"] = "osop";
  w.save(seed("safetensors", "small.safetensors").string());
  for (int t = 0; t < 3; ++t) {
    test::TinyModel m;
    if (t == 1) m.scales = {0.5f, 0.25f};
    if (t == 2) m.op_code = 99;
    const auto bytes = m.bytes();
    std::ofstream(seed("tflite", "tiny" + std::to_string(t) + ".tflite"), std::ios::binary)
        .write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
  }
}

void bank_files() {
  TemplateBank b;
  b.model_path = "model.ply";
  b.model_hash = 0x1234;
  b.options.views = 2, b.options.inplane = 1, b.options.size = 8;
  b.diameter = 40;
  b.bbox_min = {-10, -10, -10}, b.bbox_max = {10, 10, 10};
  for (int v = 0; v < 2; ++v) {
    TemplateView t;
    t.pose.t = {0, 0, 120};
    t.camera = {40, 40, 4, 4};
    t.view = v;
    b.views.push_back(t);
  }
  b.rgb.assign(2 * 64 * 3, 100);
  b.mask.assign(2 * 64, 1);
  b.xyz.assign(2 * 64 * 3, Eigen::half(1.5f));
  b.save(seed("template_bank", "two.osopbank").string());
  b.drop_maps();  // the slim bank the estimator's cache keeps
  b.save(seed("template_bank", "two_slim.osopbank").string());
}

void bop_files() {
  text("bop_json", "models_info.json",
       std::string(1, '\0') + R"({"1": {"diameter": 102.1, "min_x": -37.9, "min_y": -38.8, "min_z": -45.9, "size_x": 75.9,
 "size_y": 77.6, "size_z": 91.8, "symmetries_discrete": [[-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]],
 "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}})");
  text("bop_json", "camera.json",
       std::string(1, '\1') + R"({"cx": 325.2611, "cy": 242.04899, "depth_scale": 1.0, "fx": 572.4114, "fy": 573.57043, "height": 480, "width": 640})");
  text("bop_json", "targets.json", std::string(1, '\2') + R"([{"im_id": 3, "inst_count": 1, "obj_id": 1, "scene_id": 2}])");
  text("bop_json", "scene.json",
       std::string(1, '\3') + R"({"3": [{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 800], "obj_id": 1,
 "cam_K": [572.4, 0, 325.3, 0, 573.6, 242.0, 0, 0, 1], "depth_scale": 1.0, "bbox_obj": [1, 2, 30, 40],
 "bbox_visib": [1, 2, 30, 40], "px_count_all": 900, "px_count_visib": 800, "visib_fract": 0.9}]})");
  bop::Estimate e;
  e.scene_id = 2, e.im_id = 3, e.obj_id = 1, e.score = 0.75, e.pose.t = {1, 2, 800}, e.time = 0.5;
  bop::write_results(seed("bop_csv", "results.csv").string(), {e, e});
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: make_seeds DIR\n";
    return 2;
  }
  g_root = argv[1];
  try {
    mesh_files();
    image_files();
    weight_files();
    bank_files();
    bop_files();
  } catch (const std::exception& e) {
    std::cerr << "make_seeds: " << e.what() << "\n";
    return 1;
  }
  std::cout << "seeds in " << g_root.string() << "\n";
  return 0;
}
