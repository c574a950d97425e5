// Mesh loading: the real models in ../shared/data (LM-O PLY, HOPE textured PLY, YCB OBJ),
// a glTF written here, and every kind of bad input.
#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "mesh_samples.hpp"
#include "render/mesh.hpp"

namespace osop::test {
namespace {

namespace fs = std::filesystem;

fs::path data_dir() { return fs::path(OSOP_SHARED_DATA); }
#define REQUIRE_DATA(sub)                                                                  \
  if (!fs::exists(data_dir() / sub))                                                       \
    GTEST_SKIP() << "shared data '" << (data_dir() / sub).string() << "' is absent; skipping";

fs::path temp_file(const std::string& name, const std::string& content) {
  const fs::path p = fs::temp_directory_path() / ("osop_test_" + name);
  std::ofstream(p, std::ios::binary) << content;
  return p;
}

TEST(Mesh, LmoPlyMatchesModelsInfo) {
  REQUIRE_DATA("lmo/models/models_info.json");
  std::ifstream f(data_dir() / "lmo/models/models_info.json");
  const nlohmann::json info = nlohmann::json::parse(f);
  for (const int id : {1, 8, 10}) {
    char name[32];
    std::snprintf(name, sizeof name, "obj_%06d.ply", id);
    const Mesh m = load_mesh((data_dir() / "lmo/models" / name).string());
    const auto& e = info[std::to_string(id)];
    EXPECT_NEAR(m.diameter, e["diameter"].get<double>(), 1e-3 * e["diameter"].get<double>()) << name;
    EXPECT_NEAR(m.bbox_min.x(), e["min_x"].get<double>(), 1e-3) << name;
    EXPECT_NEAR(m.bbox_size().z(), e["size_z"].get<double>(), 1e-3) << name;
    EXPECT_EQ(m.colors.size(), m.positions.size()) << "BOP models carry vertex colours";
    EXPECT_FALSE(m.textured());
    for (const auto& c : m.colors) ASSERT_TRUE(c.minCoeff() >= 0 && c.maxCoeff() <= 1);
  }
  const Mesh m8 = load_mesh((data_dir() / "lmo/models/obj_000008.ply").string());
  EXPECT_EQ(m8.positions.size(), 12655u);
  EXPECT_EQ(m8.faces.size(), 25306u);
  const Mesh eval = load_mesh((data_dir() / "lmo/models_eval/obj_000008.ply").string());  // binary
  EXPECT_EQ(eval.positions.size(), 10215u);
  EXPECT_EQ(eval.faces.size(), 20426u);
  EXPECT_NEAR(eval.diameter, m8.diameter, 0.01 * m8.diameter);
}

TEST(Mesh, TexturedPlyAndObj) {
  REQUIRE_DATA("hope/hope_000002.ply");
  const Mesh hope = load_mesh((data_dir() / "hope/hope_000002.ply").string());
  EXPECT_TRUE(hope.textured());
  EXPECT_GT(hope.texture.width, 0);
  REQUIRE_DATA("ycb/011_banana/textured.obj");
  MeshOptions metres;
  metres.unit = LengthUnit::Metre;
  const Mesh banana = load_mesh((data_dir() / "ycb/011_banana/textured.obj").string(), metres);
  EXPECT_TRUE(banana.textured());
  EXPECT_GT(banana.diameter, 150.0);  // a banana is about 19 cm long
  EXPECT_LT(banana.diameter, 250.0);
  for (const auto& uv : banana.uvs) ASSERT_TRUE(uv.allFinite());
}

fs::path write_gltf(const tinygltf::Model& g, const std::string& name) {
  const fs::path p = fs::temp_directory_path() / name;
  tinygltf::Model copy = g;
  tinygltf::TinyGLTF w;
  EXPECT_TRUE(w.WriteGltfSceneToFile(&copy, p.string(), true, true, true, false));
  return p;
}

TEST(Mesh, GltfWithNodeTransformAndTexture) {
  const tinygltf::Model g = triangle_gltf();
  const fs::path p = write_gltf(g, "osop_test_tri.gltf");
  MeshOptions metres;
  metres.unit = LengthUnit::Metre;
  const Mesh m = load_mesh(p.string(), metres);
  ASSERT_EQ(m.positions.size(), 3u);
  EXPECT_NEAR(m.positions[1].x(), 11000.0f, 1e-2);  // (1 + 10) m in mm
  EXPECT_NEAR(m.positions[2].y(), 21000.0f, 1e-2);
  EXPECT_NEAR(m.positions[0].z(), 30000.0f, 1e-2);
  EXPECT_NEAR(m.color_factor.y(), 0.25f, 1e-6);
  EXPECT_NEAR(m.diameter, std::sqrt(2.0) * 1000, 1e-3);
}


// load_mesh(p) must throw a MeshError naming the file and containing `needle`.
void expect_error(const fs::path& p, const std::string& needle) {
  try {
    load_mesh(p.string());
    ADD_FAILURE() << p << ": no error";
  } catch (const MeshError& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(p.filename().string()), std::string::npos) << "the message must name the file: " << e.what();
  }
}

TEST(Mesh, BadInputsGiveClearErrors) {
  expect_error("/nonexistent/model.ply", "does not exist");
  expect_error(temp_file("m.stl", "solid"), "unknown format");
  expect_error(temp_file("good_header_bad_index.ply", std::string(kPlyHeader) + "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n"),
               "refers to vertex 7");
  expect_error(temp_file("nan.ply", std::string(kPlyHeader) + "0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n"), "not finite");
  expect_error(temp_file("truncated.ply", std::string(kPlyHeader) + "0 0 0\n1 0 0\n"), "truncated");
  expect_error(temp_file("empty.ply",
                         "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
                         "element face 0\nproperty list uchar int vertex_indices\nend_header\n"),
               "no vertices");
  expect_error(temp_file("notply.ply", "hello\n"), "not a PLY");
  expect_error(temp_file("bigendian.ply", "ply\nformat binary_big_endian 1.0\nend_header\n"), "unsupported format");
  expect_error(temp_file("notex.ply",
                         "ply\nformat ascii 1.0\ncomment TextureFile missing.png\nelement vertex 3\nproperty float x\n"
                         "property float y\nproperty float z\nproperty float texture_u\nproperty float texture_v\n"
                         "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                         "0 0 0 0 0\n1 0 0 1 0\n0 1 0 0 1\n3 0 1 2\n"),
               "missing");
  expect_error(temp_file("badface.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n"), "malformed face corner");
  expect_error(temp_file("badindex.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"), "out of range");
  expect_error(temp_file("degenerate.obj", "v 1 1 1\nv 1 1 1\nv 1 1 1\nf 1 2 3\n"), "degenerate");
  expect_error(temp_file("broken.gltf", "{ not json"), "cannot read glTF");
}

// Hostile files: refused with a message naming the file and the problem, never a crash,
// an unbounded allocation or undefined behaviour (issue: hostile input).
TEST(Mesh, HostileFilesAreRefused) {
  // A face list claiming 2e9 corners (allocated 16 GB before), a float list count beyond
  // size_t, a vertex index beyond int, a coordinate beyond float.
  expect_error(temp_file("hugelist.ply", std::string(kPlyHeader) + "0 0 0\n1 0 0\n0 1 0\n2000000000 0 1 2\n"), "list of");
  expect_error(temp_file("floatcount.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                                           "element face 1\nproperty list float int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n1e30 0 1 2\n"),
               "list of");
  expect_error(temp_file("bigindex.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                                         "element face 1\nproperty list uchar double vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 1e300\n"),
               "refers to vertex");
  expect_error(temp_file("bigcoord.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\n"
                                         "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1e300 0 0\n0 1 0\n3 0 1 2\n"),
               "not finite");
  // Found by fuzz_ply (each hung or read for minutes before): a negative element count
  // (read as 2^64 - 8), an element with items but no properties (an endless loop reading
  // nothing), a header claiming more vertices than the file's bytes can hold.
  expect_error(temp_file("negcount.ply", "ply\nformat binary_little_endian 1.0\nelement vertex -8\nproperty float x\nend_header\n"),
               "malformed element line");
  expect_error(temp_file("noprops.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 100000000000\nend_header\n"),
               "has 100000000000 items but no properties");
  expect_error(temp_file("overclaim.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\n"
                                          "property float y\nproperty float z\nend_header\n0123456789ab"),
               "need at least 12000000000 bytes but the file has 12");
  // ... and one whose byte count is beyond any integer (its message overflowed a cast).
  expect_error(temp_file("overclaim_huge.ply", "ply\nformat ascii 1.0\nelement vertex 6666666666666666661\nproperty float x\n"
                                               "property float y\nend_header\n0 0\n"),
               "need at least 26666666666666668");
  // glTF: a node that is its own child (a stack overflow before), a node with two parents,
  // indices out of range (a raw vector::_M_range_check before), a vertex index beyond the
  // primitive's vertices.
  tinygltf::Model g = triangle_gltf();
  g.nodes[0].children = {0};
  expect_error(write_gltf(g, "cycle.gltf"), "own ancestor");
  g = triangle_gltf();
  tinygltf::Node parent;
  parent.children = {0};
  g.nodes.push_back(parent);
  g.nodes.push_back(parent);
  g.scenes[0].nodes = {1, 2};
  expect_error(write_gltf(g, "twoparents.gltf"), "more than one parent");
  g = triangle_gltf();
  g.nodes[0].mesh = 7;
  expect_error(write_gltf(g, "badmesh.gltf"), "mesh index 7 out of range");
  g = triangle_gltf();
  g.scenes[0].nodes = {5};
  expect_error(write_gltf(g, "badnode.gltf"), "node index 5 out of range");
  g = triangle_gltf();
  g.meshes[0].primitives[0].material = 3;
  expect_error(write_gltf(g, "badmaterial.gltf"), "material index 3 out of range");
  g = triangle_gltf();
  uint16_t big = 60000;
  std::memcpy(g.buffers[0].data.data() + 9 * sizeof(float) + 2, &big, 2);
  expect_error(write_gltf(g, "badvertex.gltf"), "beyond the primitive's 3 vertices");
}

TEST(Mesh, MissingTextureFallsBackToVertexColours) {
  const fs::path p = temp_file("colour_fallback.ply",
                               "ply\nformat ascii 1.0\ncomment TextureFile missing.png\nelement vertex 3\n"
                               "property float x\nproperty float y\nproperty float z\nproperty uchar red\n"
                               "property uchar green\nproperty uchar blue\nelement face 1\n"
                               "property list uchar int vertex_indices\nend_header\n"
                               "0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0 0 0 255\n3 0 1 2\n");
  const Mesh m = load_mesh(p.string());
  EXPECT_FALSE(m.textured());
  ASSERT_EQ(m.colors.size(), 3u);
  EXPECT_FLOAT_EQ(m.colors[1].y(), 1.0f);
  EXPECT_NEAR(m.normals[0].z(), 1.0f, 1e-6) << "normals computed from the face";
}

}  // namespace
}  // namespace osop::test
