// The Vulkan runtime: device selection, reflection-checked dispatch, automatic barriers,
// sub-allocation, staged transfers, timestamps and the scheduler.
#include <cmath>
#include <cstring>
#include <numeric>
#include <vector>

#include "shaders/corr/pearson_params.h"
#include "shaders/gemm/gemm_params.h"
#include "vk/error.hpp"
#include "vk/kernel.hpp"
#include "vk/recorder.hpp"
#include "vk/shader_registry.hpp"
#include "vk/shader_table.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

class RuntimeTest : public VkTest {};

struct CopyParams {
  uint32_t n;
};

TEST_F(RuntimeTest, ReflectionReadsBindingsPushConstantsAndWorkgroup) {
  vk::Kernel& g = ctx().kernels().get(vk::shaders::gemm_nt, {{0, 16}, {1, 1}, {2, 1}, {3, 4}, {4, 2}});
  const auto& r = g.reflection();
  ASSERT_EQ(r.bindings.size(), 3u);
  EXPECT_EQ(r.bindings[0].kind, vk::BindingKind::UniformTexelBuffer);
  EXPECT_EQ(r.bindings[1].kind, vk::BindingKind::UniformTexelBuffer);
  EXPECT_EQ(r.bindings[2].kind, vk::BindingKind::StorageTexelBuffer);
  EXPECT_TRUE(r.bindings[2].writable);
  // NN sees C as float[] and as uint64_t[]: two variables, one binding.
  vk::Kernel& nn = ctx().kernels().get(vk::shaders::gemm_nn, {{0, 16}, {1, 1}, {2, 1}, {3, 8}, {4, 2}, {5, 1}});
  ASSERT_EQ(nn.reflection().bindings.size(), 3u);
  EXPECT_EQ(nn.reflection().bindings[2].kind, vk::BindingKind::StorageBuffer);
  EXPECT_TRUE(nn.reflection().bindings[2].writable);
  EXPECT_TRUE(nn.reflection().bindings[2].readable);  // beta != 0 reads C
  EXPECT_EQ(r.push_constant_size, sizeof(shader::GemmParams));
  EXPECT_EQ(r.local_size_spec_id[0], 0);
  EXPECT_EQ(g.local_size()[0], 16u);

  vk::Kernel& p = ctx().kernels().get(vk::shaders::pearson_norm_f32, {{0, 64}});
  ASSERT_EQ(p.reflection().bindings.size(), 2u);
  EXPECT_FALSE(p.reflection().bindings[0].writable);  // readonly input
  EXPECT_FALSE(p.reflection().bindings[1].readable);  // writeonly output
  EXPECT_EQ(&p, &ctx().kernels().get(vk::shaders::pearson_norm_f32, {{0, 64}})) << "pipelines are cached";
}

// The generated table's ids are the modules' own (SPIR-V reflection of the embedded code).
TEST_F(RuntimeTest, ShaderTableIdsAreTheModulesSpecializationConstants) {
  const vk::Reflection conv = vk::reflect_spirv(vk::shader_spirv(vk::shaders::conv2d.name));
  std::vector<std::pair<uint32_t, std::string>> got;
  for (const auto& c : conv.spec_constants) got.emplace_back(c.id, c.name);
  using C = vk::shaders::Conv2d;
  const std::vector<std::pair<uint32_t, std::string>> want = {
      {C::local_size_x, "local_size_x"}, {C::tm, "TM"}, {C::tn, "TN"}, {C::activation, "ACTIVATION"}, {C::channel_lanes, "CHANNEL_LANES"}};
  EXPECT_EQ(got, want);
  const vk::Reflection dw = vk::reflect_spirv(vk::shader_spirv(vk::shaders::depthwise_conv.name));
  ASSERT_NE(dw.spec_constant(vk::shaders::DepthwiseConv::dil), nullptr);
  EXPECT_EQ(dw.spec_constant(vk::shaders::DepthwiseConv::dil)->name, "DIL");
  EXPECT_EQ(dw.spec_constant(vk::shaders::DepthwiseConv::dil)->default_value, 1u);
  using G = vk::shaders::Gemm;
  const vk::Reflection gemm = vk::reflect_spirv(vk::shader_spirv(vk::shaders::gemm_nn.name));
  EXPECT_EQ(gemm.local_size_spec_id, (std::array<int, 3>{int(G::local_size_x), int(G::local_size_y), int(G::local_size_z)}));
  EXPECT_EQ(gemm.spec_constant(G::tm)->name, "TM");
  EXPECT_EQ(gemm.spec_constant(G::tm)->default_value, 8u);
}

// A constant id the shader does not declare fails when the pipeline is made, naming what it
// declares (it used to be ignored silently by the driver).
TEST_F(RuntimeTest, UndeclaredSpecializationConstantFailsAtPipelineCreation) {
  try {
    ctx().kernels().get(vk::shaders::conv2d, {{vk::shaders::Conv2d::local_size_x, 16}, {7, 4}});
    FAIL() << "an undeclared specialization constant id was accepted";
  } catch (const vk::Error& e) {
    EXPECT_NE(std::string(e.what()).find("specialization constant id 7 is not declared by the shader (it declares 0 local_size_x, "
                                         "3 TM, 4 TN, 5 ACTIVATION, 6 CHANNEL_LANES)"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(ctx().kernels().get(vk::shaders::copy_vec4, {{0, 64}, {0, 32}}), vk::Error);  // given twice
}

TEST_F(RuntimeTest, UnknownShaderListsTheEmbeddedOnes) {
  try {
    vk::shader_spirv("no_such_kernel");
    FAIL();
  } catch (const vk::Error& e) {
    EXPECT_NE(std::string(e.what()).find("gemm_nt"), std::string::npos) << e.what();
  }
}

TEST_F(RuntimeTest, DispatchChecksBindingsPushConstantsAndGrid) {
  vk::Kernel& k = ctx().kernels().get(vk::shaders::pearson_norm_f32, {{0, 64}});
  vk::Buffer a(ctx(), 1024, vk::MemoryUsage::Device, "a"), b(ctx(), 1024, vk::MemoryUsage::Device, "b");
  vk::Recorder rec = sched().record();
  shader::PearsonParams p{1, 4, 4, 4, 0, 0};
  EXPECT_THROW(rec.dispatch(k, {a.span()}, p, {64}), vk::Error);                 // 1 of 2 buffers
  EXPECT_THROW(rec.dispatch(k, {a.span(), b.span()}, {64}), vk::Error);          // no push constants
  struct Wrong { uint32_t n, extra; } w{1, 0};
  EXPECT_THROW(rec.dispatch(k, {a.span(), b.span()}, w, {64}), vk::Error);       // wrong size
  EXPECT_THROW(rec.dispatch(k, {a.span(4, 512), b.span()}, p, {32}), vk::Error);  // misaligned
  vk::Kernel& g = ctx().kernels().get(vk::shaders::gemm_nt, {{0, 16}, {1, 1}, {2, 1}, {3, 4}, {4, 2}});
  shader::GemmParams gp{};
  EXPECT_THROW(rec.dispatch(g, {a.span(), b.span(), a.span()}, gp, {16}), vk::Error)
      << "a texel binding without a format must be rejected";
  EXPECT_EQ(rec.dispatch_count(), 0u);
  rec.dispatch(k, {a.span(), b.span()}, p, {64});
  EXPECT_EQ(rec.dispatch_count(), 1u);
  sched().run(rec);
}

// A grid beyond the device's group-count limit runs as several dispatches (vkCmdDispatchBase):
// every invocation of the whole grid runs once, the ones past the limit included.
TEST_F(RuntimeTest, GridBeyondTheGroupLimitIsSplit) {
  const uint32_t lim = ctx().caps().max_workgroup_count[0];
  if (lim > (1u << 20)) GTEST_SKIP() << "maxComputeWorkGroupCount[0] is " << lim << ": too large to exceed in a test";
  vk::Kernel& k = ctx().kernels().get(vk::shaders::pearson_norm_f32, {{0, 64}});
  const uint32_t rows = (lim + 1) * 64 + 5;  // past the limit, and not a whole group
  std::vector<float> in(size_t(rows) * 2);
  for (uint32_t r = 0; r < rows; ++r) in[2 * r] = float(r % 3), in[2 * r + 1] = 1.0f;  // rising, constant, falling
  vk::Buffer a(ctx(), in.size() * 4, vk::MemoryUsage::Device, "in"), b(ctx(), in.size() * 4, vk::MemoryUsage::Device, "out");
  sched().upload(a, in.data(), in.size() * 4);
  vk::Recorder rec = sched().record();
  rec.fill(b.span(), 0x7fc00000u);  // NaN: a row never written stays NaN
  rec.dispatch(k, {a.span(), b.span()}, shader::PearsonParams{rows, 2, 2, 2, 0, 0}, {rows});
  sched().run(rec);
  const std::vector<float> out = sched().download<float>(b, in.size());
  const float h = float(std::sqrt(0.5));
  uint32_t wrong = 0, first = rows;
  for (uint32_t r = 0; r < rows; ++r) {
    const float want = r % 3 == 0 ? -h : r % 3 == 1 ? 0.0f : h;  // (x - mean) / norm, first column
    if (!(std::abs(out[2 * r] - want) < 1e-6f && std::abs(out[2 * r + 1] + want) < 1e-6f)) ++wrong, first = std::min(first, r);
  }
  EXPECT_EQ(wrong, 0u) << "first wrong row " << first << " of " << rows << " (limit " << lim << " groups of 64)";
}

TEST_F(RuntimeTest, BarriersFollowHazards) {
  vk::Kernel& k = ctx().kernels().get(vk::shaders::copy_vec4, {{0, 64}});
  const size_t n = 1000;
  std::vector<float> src(n * 4);
  std::iota(src.begin(), src.end(), 1.0f);
  vk::Buffer a(ctx(), n * 16, vk::MemoryUsage::Device, "a"), b(ctx(), n * 16, vk::MemoryUsage::Device, "b"),
      c(ctx(), n * 16, vk::MemoryUsage::Device, "c"), d(ctx(), n * 16, vk::MemoryUsage::Device, "d");
  sched().upload(a, src.data(), src.size() * 4);
  CopyParams p{uint32_t(n)};
  // Binding 0 reads RGBA32UI texels; binding 1 is a storage buffer (the format is ignored there).
  auto T = [](vk::BufferSpan s) { return s.as_texels(VK_FORMAT_R32G32B32A32_UINT); };
  vk::Recorder rec = sched().record();
  rec.dispatch(k, {T(a.span()), T(b.span())}, p, {uint32_t(n)});  // a -> b
  EXPECT_EQ(rec.barrier_count(), 0u);
  rec.dispatch(k, {T(a.span()), T(d.span())}, p, {uint32_t(n)});  // a -> d: read-read
  EXPECT_EQ(rec.barrier_count(), 0u);
  rec.dispatch(k, {T(b.span()), T(c.span())}, p, {uint32_t(n)});  // b -> c: RAW
  EXPECT_EQ(rec.barrier_count(), 1u);
  rec.dispatch(k, {T(d.span()), T(b.span())}, p, {uint32_t(n)});  // writes b after its read: WAR
  EXPECT_EQ(rec.barrier_count(), 2u);
  CopyParams half{uint32_t(n / 2)};
  rec.dispatch(k, {T(c.span(0, n * 8)), T(b.span(0, n * 8))}, half, {uint32_t(n / 2)});  // WAW
  EXPECT_EQ(rec.barrier_count(), 3u);
  // The other half of b: disjoint from the pending write, no barrier.
  rec.dispatch(k, {T(d.span(n * 8, n * 8)), T(b.span(n * 8, n * 8))}, half, {uint32_t(n / 2)});
  EXPECT_EQ(rec.barrier_count(), 3u);
  sched().run(rec);
  std::vector<float> got(n * 4);
  for (const vk::Buffer* buf : {&b, &c, &d}) {
    sched().download(*buf, got.data(), got.size() * 4);
    EXPECT_EQ(got, src) << buf->name() << ": every copy in the chain must see the writes before it";
  }
}

TEST_F(RuntimeTest, SubAllocationSharesBlocksAndReusesFreedSpace) {
  const size_t blocks_before = ctx().allocator().block_count();
  const uint64_t used_before = ctx().allocator().bytes_in_use();
  {
    std::vector<vk::Buffer> small;
    for (int i = 0; i < 200; ++i) small.emplace_back(ctx(), 4096 + i, vk::MemoryUsage::Device, "small");
    EXPECT_LE(ctx().allocator().block_count(), blocks_before + 1) << "200 small buffers, one block";
    EXPECT_GE(ctx().allocator().bytes_in_use(), used_before + 200 * 4096);
  }
  EXPECT_EQ(ctx().allocator().bytes_in_use(), used_before) << "freed space is returned";
  {
    vk::Buffer big(ctx(), 100ull << 20, vk::MemoryUsage::Device, "big");  // dedicated
    EXPECT_GE(ctx().allocator().bytes_in_use(), used_before + (100ull << 20));
  }
  EXPECT_EQ(ctx().allocator().bytes_in_use(), used_before);
  EXPECT_THROW(vk::Buffer(ctx(), 0, vk::MemoryUsage::Device, "empty"), vk::Error);
}

TEST_F(RuntimeTest, UploadDownloadRoundTripWithOffsets) {
  vk::Buffer b(ctx(), 1 << 20, vk::MemoryUsage::Device, "rt");
  std::vector<uint8_t> data(12345);
  for (size_t i = 0; i < data.size(); ++i) data[i] = uint8_t(i * 7 + 3);
  sched().upload(b, data.data(), data.size(), 1001);
  std::vector<uint8_t> got(data.size());
  sched().download(b, got.data(), got.size(), 1001);
  EXPECT_EQ(got, data);
  EXPECT_THROW(sched().upload(b, data.data(), data.size(), (1 << 20) - 10), vk::Error);
  EXPECT_THROW(sched().download(b, got.data(), got.size(), 1 << 20), vk::Error);
  // Through a staging buffer too (a host-invisible device buffer on discrete GPUs).
  vk::Buffer up(ctx(), 4096, vk::MemoryUsage::Upload, "up");
  sched().upload(up, data.data(), 4096);
  vk::Recorder rec = sched().record();
  rec.copy(up.span(), b.span(0, 4096));
  sched().run(rec);
  sched().download(b, got.data(), 4096);
  EXPECT_TRUE(std::equal(data.begin(), data.begin() + 4096, got.begin()));
}

// A buffer replaced or destroyed after a recording used it stays alive until that recording
// completes: its memory is neither freed nor handed to the buffer that replaces it (the
// arena's growing slot). Before Buffer::lifetime the replacement, the same size, took the
// freed range and its upload overwrote what the recorded copy was to read.
TEST_F(RuntimeTest, BufferUsedByARecordingOutlivesItsOwner) {
  const size_t n = 64 << 10;
  std::vector<uint32_t> old_data(n), new_data(n, 0xdeadbeefu);
  for (size_t i = 0; i < n; ++i) old_data[i] = uint32_t(i * 2654435761u);
  vk::Buffer src(ctx(), n * 4, vk::MemoryUsage::Device, "slot"), dst(ctx(), n * 4, vk::MemoryUsage::Device, "dst");
  sched().upload(src, old_data.data(), n * 4);
  const uint64_t in_use = ctx().allocator().bytes_in_use();
  vk::Recorder rec = sched().record();
  rec.copy(src.span(), dst.span());
  src = vk::Buffer(ctx(), n * 4, vk::MemoryUsage::Device, "slot, regrown");  // the old one is still recorded
  EXPECT_GE(ctx().allocator().bytes_in_use(), in_use + n * 4) << "the replaced buffer's memory must not be reused yet";
  sched().upload(src, new_data.data(), n * 4);
  {
    vk::Buffer gone(ctx(), 4096, vk::MemoryUsage::Device, "destroyed before submit");
    rec.fill(gone.span(), 7u);
  }
  sched().run(rec);
  EXPECT_EQ(sched().download<uint32_t>(dst, n), old_data);
  EXPECT_EQ(sched().download<uint32_t>(src, n), new_data);
  EXPECT_LE(ctx().allocator().bytes_in_use(), in_use) << "released once the recording completed";
}

// Recorded uploads are staged at once and run in order with the recorded work.
TEST_F(RuntimeTest, RecordedUploadsAreOrderedWithTheWork) {
  std::vector<float> a(1000), b(1000);
  for (size_t i = 0; i < a.size(); ++i) a[i] = float(i), b[i] = -float(i);
  vk::Buffer x(ctx(), 4000, vk::MemoryUsage::Device, "x"), y(ctx(), 4000, vk::MemoryUsage::Device, "y"),
      z(ctx(), 4000, vk::MemoryUsage::Device, "z");
  vk::Recorder rec = sched().record();
  rec.upload(x.span(), a.data(), 4000);
  rec.copy(x.span(), y.span());
  rec.upload(x.span(), b.data(), 4000);  // after the copy that read a
  std::fill(a.begin(), a.end(), 5.0f);   // the caller's memory is free at once
  rec.copy(x.span(), z.span());
  EXPECT_THROW(rec.upload(x.span(0, 16), b.data(), 32), vk::Error);
  sched().run(rec);
  const auto gy = sched().download<float>(y, 1000), gz = sched().download<float>(z, 1000);
  for (size_t i = 0; i < 1000; ++i) {
    ASSERT_EQ(gy[i], float(i)) << i;
    ASSERT_EQ(gz[i], -float(i)) << i;
  }
}

// The benchmark shaders are kernels too: fma_peak against the same recurrence on the host.
TEST_F(RuntimeTest, FmaPeakComputesItsRecurrence) {
  vk::Kernel& k = ctx().kernels().get(vk::shaders::fma_peak, {{0, 64}});
  const uint32_t threads = 200, iters = 77;  // 200 is not a multiple of the workgroup
  vk::Buffer out(ctx(), 256 * 4, vk::MemoryUsage::Device, "out");
  struct P {
    uint32_t iters;
    float seed;
  } p{iters, 0.5f};
  vk::Recorder r = sched().record();
  r.dispatch(k, {out.span()}, p, {256});
  sched().run(r);
  const auto got = sched().download<float>(out, threads);
  for (uint32_t id : {0u, 3u, 199u}) {
    double sum = 0;
    for (int i = 0; i < 16; ++i) {
      float v = 0.5f + float(id & 7u) * 1e-3f + float(i);
      for (uint32_t it = 0; it < iters; ++it) v = std::fma(v, 0.999f, 1e-4f);
      sum += v;
    }
    EXPECT_NEAR(got[id], sum, 1e-5 * std::abs(sum)) << "invocation " << id;
  }
}

TEST_F(RuntimeTest, TimestampsAndTickets) {
  if (!ctx().caps().timestamps) GTEST_SKIP() << "device has no timestamps";
  vk::Kernel& k = ctx().kernels().get(vk::shaders::fma_peak, {{0, 64}});
  vk::Buffer out(ctx(), 64 * 64 * 4, vk::MemoryUsage::Device, "out");
  struct P {
    uint32_t iters;
    float seed;
  } p{256, 1.0f};
  vk::Recorder r1 = sched().record(vk::Profiling::PerCommand);
  r1.dispatch(k, {out.span()}, p, {64 * 64}, "first");
  r1.dispatch(k, {out.span()}, p, {64 * 64}, "second");
  auto prof = r1.profile();
  const uint64_t t1 = sched().submit(r1);
  vk::Recorder r2 = sched().record();
  r2.fill(out.span(), 0);
  const uint64_t t2 = sched().submit(r2);
  EXPECT_GT(t2, t1);
  sched().wait(t2);
  EXPECT_TRUE(sched().finished(t1));
  ASSERT_TRUE(prof->ready);
  ASSERT_EQ(prof->entries.size(), 2u);
  EXPECT_EQ(prof->entries[0].label, "first");
  EXPECT_EQ(prof->entries[1].label, "second");
  EXPECT_GT(prof->total_ms, 0.0);
  EXPECT_EQ(sched().download<float>(out, 1)[0], 0.0f) << "the fill ran after the dispatches";
  EXPECT_THROW(sched().wait(t2 + 100), vk::Error);
}

// The layer is really on under ctest, and its messages are counted: an invalid call on a
// separate validated context must raise the count.
TEST_F(RuntimeTest, ValidationLayerReportsErrors) {
  if (!ctx().validation_enabled()) GTEST_SKIP() << "OSOP_VALIDATION is not set";
  vk::ContextOptions o;
  o.validation = 1;
  o.print_validation = false;
  vk::Context other(o);
  VkBufferCreateInfo ci{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  ci.size = 0;  // VUID-VkBufferCreateInfo-size-00912
  ci.usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT;
  VkBuffer buf = VK_NULL_HANDLE;
  const uint64_t before = other.validation_messages();
  if (vkCreateBuffer(other.device(), &ci, nullptr, &buf) == VK_SUCCESS && buf)
    vkDestroyBuffer(other.device(), buf, nullptr);
  EXPECT_GT(other.validation_messages(), before);
}

TEST_F(RuntimeTest, DeviceSelection) {
  vk::ContextOptions o;
  o.validation = 0;
  o.device = "0";
  EXPECT_NO_THROW(vk::Context{o});
  o.device = "99";
  EXPECT_THROW(vk::Context{o}, vk::Error);
  o.device = "no-such-gpu-name";
  try {
    vk::Context c{o};
    FAIL();
  } catch (const vk::Error& e) {
    EXPECT_NE(std::string(e.what()).find("no-such-gpu-name"), std::string::npos) << e.what();
  }
  const auto devices = vk::list_devices();
  ASSERT_FALSE(devices.empty());
  o.device = devices[0].caps.device_name.substr(0, 4);  // by part of its name
  EXPECT_NO_THROW(vk::Context{o});
  EXPECT_GT(ctx().caps().max_storage_buffer_range, 0u);
  EXPECT_GE(ctx().caps().subgroup_size, 1u);
}

}  // namespace
}  // namespace osop::test

// ---- the pipeline cache on disk ---------------------------------------------------------
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "vk/context.hpp"
#include "vk/pipeline_cache.hpp"

namespace osop::test {
namespace {

// A process that compiles a pipeline leaves a checked cache file; a flipped byte or a
// truncated file is detected, ignored (the driver never sees it) and replaced at exit.
TEST(PipelineCache, PersistsAndRecoversFromCorruption) {
  const auto dir = std::filesystem::temp_directory_path() / ("osop_pc_" + std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  setenv("OSOP_CACHE_DIR", dir.c_str(), 1);
  std::string path;
  {
    vk::Context ctx;
    ctx.kernels().get(vk::shaders::fma_peak);
    path = ctx.kernels().pipeline_cache_file();
  }
  ASSERT_FALSE(path.empty());
  EXPECT_EQ(std::filesystem::path(path).parent_path(), dir);
  bool corrupt = true;
  const std::vector<uint8_t> saved = vk::read_pipeline_cache(path, &corrupt);
  EXPECT_FALSE(corrupt);
  ASSERT_GE(saved.size(), 32u) << "at least the Vulkan pipeline-cache header";
  const auto size = std::filesystem::file_size(path);
  for (const bool truncate : {false, true}) {
    if (truncate) {
      std::filesystem::resize_file(path, size - 1);
    } else {
      std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
      f.seekg(std::streamoff(size - 1));
      const char c = char(f.get() ^ 0x5a);
      f.seekp(std::streamoff(size - 1));
      f.put(c);
    }
    EXPECT_TRUE(vk::read_pipeline_cache(path, &corrupt).empty());
    EXPECT_TRUE(corrupt) << (truncate ? "truncated" : "flipped byte");
    {
      vk::Context ctx;  // warns, starts from an empty cache
      ctx.kernels().get(vk::shaders::fma_peak);
    }
    EXPECT_EQ(vk::read_pipeline_cache(path, &corrupt), saved);
    EXPECT_FALSE(corrupt) << "rewritten at exit";
  }
  setenv("OSOP_PIPELINE_CACHE", "0", 1);
  {
    vk::Context ctx;
    EXPECT_EQ(ctx.kernels().pipeline_cache_file(), "");
  }
  unsetenv("OSOP_PIPELINE_CACHE");
  unsetenv("OSOP_CACHE_DIR");
  std::filesystem::remove_all(dir);
}

// lavapipe compiles a kernel per variant key, and Mesa 22.3's key reads bits of each texel
// view's byte size (a union read as a mip level); the recorder sets those bits alike for
// every view (texel_view_range), so dispatches over tensors of any size share one compiled
// variant and a second process finds in Mesa's disk cache every variant the first compiled
// (docs/lavapipe.md: the cold start). Counted as the disk cache's entries; without the
// canonical range, the 4,096-texel view (65,536 bytes) added an entry.
TEST(DriverCache, ViewsOfAnySizeShareOneCompiledVariant) {
  const auto dir = std::filesystem::temp_directory_path() / ("osop_mesa_" + std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);  // Mesa makes only the last folder of its path
  setenv("MESA_SHADER_CACHE_DIR", (dir / "mesa").c_str(), 1);
  setenv("OSOP_CACHE_DIR", (dir / "osop").c_str(), 1);
  bool cpu = false;
  auto entries_after = [&](const std::vector<uint32_t>& texels) {
    {
      vk::Context ctx;
      cpu = ctx.caps().is_cpu;
      vk::Scheduler sched(ctx);
      vk::Kernel& k = ctx.kernels().get(vk::shaders::copy_vec4, {{0, 64}});
      for (const uint32_t n : texels) {
        vk::Buffer a(ctx, n * 16ull, vk::MemoryUsage::Device, "a"), b(ctx, n * 16ull, vk::MemoryUsage::Device, "b");
        vk::Recorder rec = sched.record();
        rec.dispatch(k, {a.span().as_texels(VK_FORMAT_R32G32B32A32_UINT), b.span().as_texels(VK_FORMAT_R32G32B32A32_UINT)},
                     CopyParams{n}, {n});
        sched.run(rec);
      }
    }  // the device's destruction waits for Mesa's cache writes
    size_t n = 0;
    std::error_code ec;
    for (const auto& e : std::filesystem::recursive_directory_iterator(dir / "mesa", ec))
      if (e.is_regular_file() && e.path().filename() != "index") ++n;
    return n;
  };
  const size_t one = entries_after({1000});
  if (!cpu || one == 0) {
    std::filesystem::remove_all(dir);
    GTEST_SKIP() << "not lavapipe with Mesa's disk cache: nothing to count";
  }
  EXPECT_EQ(entries_after({1000, 4096, 4112, 8192, 777}), one) << "views of other sizes compiled other variants";
  unsetenv("MESA_SHADER_CACHE_DIR");
  unsetenv("OSOP_CACHE_DIR");
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace osop::test
