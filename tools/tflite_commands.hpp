// osop classify and osop tflite: the user-facing checks of an imported TFLite network.
#pragma once

#include <string>
#include <vector>

namespace osop::cli {

struct ClassifyArgs {
  std::string tflite, labels;
  std::vector<std::string> images;
  int top = 5;
  bool json = false;
  bool profile = false;  // per-layer GPU times (timestamp queries) of the first image
};
// Top-k classes of each image (resized to the network input as PIL's bilinear does).
int cmd_classify(const ClassifyArgs& a);
// The graph: inputs, outputs, every operator with its tensors.
int cmd_tflite_info(const std::string& path);
// The MobileNetV2 of a TFLite file as osop weights (nets/arch.hpp names), safetensors.
int cmd_import_tflite(const std::string& path, const std::string& out, int blocks, bool f16);

}  // namespace osop::cli
