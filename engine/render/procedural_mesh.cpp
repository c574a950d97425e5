#include "render/procedural_mesh.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <functional>

namespace osop {
namespace {

using Surface = std::function<Eigen::Vector3f(float u, float v)>;

// A (nu+1) x (nv+1) vertex grid over the parametric surface, uv rescaled into the atlas
// cell [u0, u0+du] x [v0, v0+dv] of the texture.
void add_grid(Mesh& m, const Surface& f, int nu, int nv, float u0, float du, float v0, float dv) {
  const int base = int(m.positions.size());
  for (int j = 0; j <= nv; ++j)
    for (int i = 0; i <= nu; ++i) {
      const float u = float(i) / nu, v = float(j) / nv;
      m.positions.push_back(f(u, v));
      m.uvs.emplace_back(u0 + du * u, v0 + dv * v);
    }
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      const int a = base + j * (nu + 1) + i, b = a + 1, c = a + nu + 1, d = c + 1;
      m.faces.emplace_back(a, b, d);
      m.faces.emplace_back(a, d, c);
    }
}

void add_box(Mesh& m, const Eigen::Vector3f& h, const Eigen::Affine3f& T) {
  // Six faces, each its own cell of a 3 x 2 atlas.
  for (int face = 0; face < 6; ++face) {
    const int axis = face / 2;
    const float sign = face % 2 ? 1.f : -1.f;
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    add_grid(m, [&](float u, float v) {
      Eigen::Vector3f p;
      p[axis] = sign * h[axis];
      p[a1] = (2 * u - 1) * h[a1] * sign;
      p[a2] = (2 * v - 1) * h[a2];
      return Eigen::Vector3f(T * p);
    }, 4, 4, float(face % 3) / 3, 1.f / 3, float(face / 3) / 2, 0.5f);
  }
}

void add_frustum(Mesh& m, float r0, float r1, float height, const Eigen::Affine3f& T) {
  add_grid(m, [&](float u, float v) {
    const float a = 2 * float(M_PI) * u, r = r0 + (r1 - r0) * v;
    return Eigen::Vector3f(T * Eigen::Vector3f(r * std::cos(a), r * std::sin(a), (v - 0.5f) * height));
  }, 32, 4, 0, 1, 0, 0.7f);
  for (int cap = 0; cap < 2; ++cap) {
    const float r = cap ? r1 : r0, z = (cap ? 0.5f : -0.5f) * height;
    add_grid(m, [&](float u, float v) {
      const float a = 2 * float(M_PI) * u * (cap ? 1 : -1), rr = r * v;
      return Eigen::Vector3f(T * Eigen::Vector3f(rr * std::cos(a), rr * std::sin(a), z));
    }, 32, 2, 0.5f * cap, 0.5f, 0.7f, 0.3f);
  }
}

void add_ellipsoid(Mesh& m, const Eigen::Vector3f& r, const Eigen::Affine3f& T) {
  add_grid(m, [&](float u, float v) {
    const float a = 2 * float(M_PI) * u, b = float(M_PI) * (v - 0.5f);
    return Eigen::Vector3f(T * Eigen::Vector3f(r.x() * std::cos(b) * std::cos(a), r.y() * std::cos(b) * std::sin(a), r.z() * std::sin(b)));
  }, 32, 16, 0, 1, 0, 1);
}

void add_torus(Mesh& m, float R, float r, const Eigen::Affine3f& T) {
  add_grid(m, [&](float u, float v) {
    const float a = 2 * float(M_PI) * u, b = 2 * float(M_PI) * v;
    return Eigen::Vector3f(T * Eigen::Vector3f((R + r * std::cos(b)) * std::cos(a), (R + r * std::cos(b)) * std::sin(a), r * std::sin(b)));
  }, 32, 12, 0, 1, 0, 1);
}

}  // namespace

Mesh procedural_mesh(std::mt19937_64& rng, const BackgroundSource& textures) {
  std::uniform_real_distribution<float> u(0, 1);
  Mesh m;
  const int parts = u(rng) < 0.5f ? 1 : 2 + int(u(rng) * 2);
  const float size = 30 + 70 * u(rng);  // half-extent of the first part, mm
  for (int p = 0; p < parts; ++p) {
    Eigen::Affine3f T = Eigen::Affine3f::Identity();
    const float s = p == 0 ? size : size * (0.3f + 0.5f * u(rng));
    if (p > 0) {
      // Draws written out last to first, the order that made every seed's meshes so far
      // (argument order is unspecified: GCC takes the last first, clang the first).
      const float oz = 2 * u(rng) - 1, oy = 2 * u(rng) - 1, ox = 2 * u(rng) - 1;
      T.translate(Eigen::Vector3f(ox, oy, oz) * size * 0.8f);
      std::mt19937_64 r2(rng());
      T.rotate(Eigen::Matrix3f(random_rotation(r2).cast<float>()));
    }
    const auto dims = [&] {
      const float dz = s * (0.3f + 0.7f * u(rng)), dy = s * (0.3f + 0.7f * u(rng)), dx = s * (0.3f + 0.7f * u(rng));
      return Eigen::Vector3f(dx, dy, dz);
    };
    switch (int(u(rng) * 5)) {
      case 0: add_box(m, dims(), T); break;
      case 1: {
        const float h = 2 * s * (0.4f + 0.6f * u(rng)), r1 = s * (0.2f + 0.6f * u(rng)), r0 = s * (0.2f + 0.6f * u(rng));
        add_frustum(m, r0, r1, h, T);
        break;
      }
      case 2: add_ellipsoid(m, dims(), T); break;
      case 3: { const float R = s * (0.5f + 0.4f * u(rng)); add_torus(m, R, R * (0.15f + 0.35f * u(rng)), T); break; }
      default: {
        const float h = 2 * s * (0.5f + 0.5f * u(rng)), r0 = s * (0.3f + 0.5f * u(rng));
        add_frustum(m, r0, 0.f, h, T);
        break;
      }
    }
  }
  // Centre the model on its bounding box, as BOP models are (roughly).
  Eigen::Vector3f lo = m.positions[0], hi = lo;
  for (const auto& q : m.positions) lo = lo.cwiseMin(q), hi = hi.cwiseMax(q);
  for (auto& q : m.positions) q -= 0.5f * (lo + hi);
  m.texture = textures.draw(256, 256, rng, 0.5);
  m.source = "procedural";
  finalize_mesh(m);
  return m;
}

}  // namespace osop
