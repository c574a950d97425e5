// Pictures of an estimate, like the paper's figure 1: the image with ground-truth (green)
// and estimated (blue) cuboids and the stage-1 mask tinted red; beside it the instance
// crop with its stage-3 matches coloured by object coordinates, and the matched template.
#pragma once

#include <optional>

#include "pipeline/estimator.hpp"

namespace osop::pipeline {

// Draws the model's bounding-box cuboid at `pose` (bbox in model mm) into img (RGB).
void draw_cuboid(Image8& img, const Intrinsics& K, const Pose& pose, const Eigen::Vector3f& bbox_min,
                 const Eigen::Vector3f& bbox_max, const uint8_t rgb[3], int thickness = 2);

// The figure: image panel, then for the best estimate crop + matches and the template.
Image8 overlay(const Image8& rgb, const Intrinsics& K, const EstimateResult& r, const ObjectModel& obj,
               const std::optional<Pose>& ground_truth = std::nullopt);

}  // namespace osop::pipeline
