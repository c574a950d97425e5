// Pose errors exactly as the BOP toolkit computes them (bop_toolkit_lib/pose_error.py,
// misc.get_symmetry_transformations). Points are the evaluation model's vertices (mm).
//   add   mean ||(R_e x + t_e) - (R_g x + t_g)||
//   adi   ADD-S: for every GT-posed vertex, the distance to the nearest estimated vertex;
//         the mean (a kd-tree over the estimated vertices)
//   mssd  min over symmetries S of max over x of ||(R_e x + t_e) - (R_g S x + t_g)||
//   mspd  the same, with both point sets projected by K, in pixels
// Degenerate estimates (points at z = 0, NaN) give inf or NaN, which never count as
// correct; nothing throws.
#pragma once

#include <vector>

#include "io/bop.hpp"

namespace osop::eval {

using Points = std::vector<Eigen::Vector3d>;

// Identity, the discrete symmetries, and the continuous ones discretised so that the
// vertex furthest from the axis moves at most max_step * diameter between steps
// (ceil(pi / max_step) rotations), combined as the toolkit combines them.
std::vector<bop::Symmetry> symmetry_transformations(const bop::ModelInfo& info, double max_step = 0.01);

double add(const Pose& est, const Pose& gt, const Points& pts);
double adi(const Pose& est, const Pose& gt, const Points& pts);
double mssd(const Pose& est, const Pose& gt, const Points& pts, const std::vector<bop::Symmetry>& syms);
double mspd(const Pose& est, const Pose& gt, const Points& pts, const std::vector<bop::Symmetry>& syms,
            const Intrinsics& K);

}  // namespace osop::eval
