#include "pipeline/view_refinement.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <stdexcept>

#include "nets/cell_head.hpp"
#include "nets/pretrained_cells.hpp"
#include "render/view_sampling.hpp"

namespace osop::pipeline {

std::vector<std::vector<float>> describe_views(Networks& n, const ObjectModel& obj, const std::vector<BankTemplate>& maps) {
  if (!n.cells) throw std::invalid_argument("stage 2's view refinement needs the pretrained extractor (Networks' pretrained_path)");
  std::vector<Image8> rgb;
  rgb.reserve(maps.size());
  for (const BankTemplate& m : maps) rgb.push_back(m.rgb);
  const std::vector<float> d = n.cells->describe(rgb);
  const int C = n.cells->options().cells;
  const size_t dim = size_t(n.cells->dim());
  std::vector<std::vector<float>> out(maps.size());
  for (size_t i = 0; i < maps.size(); ++i) {
    out[i].assign(d.begin() + long(i * dim), d.begin() + long((i + 1) * dim));
    if (obj.cells_headed) n.cell_head->project(out[i].data(), 1, C);
    if (obj.cells_weighted) {  // as load_object weights the bank's
      std::vector<float> cov = nets::mask_cell_coverage(maps[i].mask.data(), maps[i].rgb.width, C);
      round_coverage_as_cached(cov);
      nets::weight_cells(out[i].data(), cov, n.cells->channels(), C);
    }
  }
  return out;
}

RefinedView refine_view(Networks& n, const ObjectModel& obj, const std::vector<float>& query, const TemplateView& start,
                        const ViewRefineOptions& o) {
  if (!n.cells) throw std::invalid_argument("stage 2's view refinement needs the pretrained extractor (Networks' pretrained_path)");
  if (query.size() != size_t(n.cells->dim()))
    throw std::invalid_argument("refine_view: the query has " + std::to_string(query.size()) + " values, the cells " +
                                std::to_string(n.cells->dim()));
  if (o.rounds < 0 || !(o.first_step > 0)) throw std::invalid_argument("refine_view: rounds must be >= 0 and the first step positive");
  const auto score = [&](const std::vector<float>& t) {
    double s = 0;
    for (size_t i = 0; i < t.size(); ++i) s += double(query[i]) * t[i];
    return s;
  };
  const TemplateViewOptions& vo = obj.bank.options;
  const double deg = M_PI / 180.0;
  double step_out = o.first_step * view_spacing_deg(vo.views) * deg, step_in = o.first_step * 360.0 / std::max(1, vo.inplane) / std::max(1, o.inplane_divisions) * deg;
  RefinedView best;
  best.view = start;
  {
    std::vector<BankTemplate> m = obj.render_views(n, {start});
    best.similarity = best.start_similarity = score(describe_views(n, obj, m).front());
    best.maps = std::move(m.front());
    best.rendered = 1;
  }
  for (int r = 0; r < o.rounds; ++r) {
    // The six neighbours, turned about the template camera's own axes (left-multiplied).
    std::vector<TemplateView> cand;
    for (int axis = 0; axis < 3; ++axis)
      for (int sign : {-1, 1}) {
        const double a = sign * (axis < 2 ? step_out : step_in);
        const Eigen::Matrix3d R = Eigen::AngleAxisd(a, Eigen::Vector3d::Unit(axis)).toRotationMatrix() * best.view.pose.R;
        cand.push_back(template_view(obj.mesh, vo, R));
      }
    std::vector<BankTemplate> maps = obj.render_views(n, cand);
    const std::vector<std::vector<float>> d = describe_views(n, obj, maps);
    best.rendered += int(cand.size());
    size_t k = cand.size();
    double top = best.similarity;
    for (size_t i = 0; i < cand.size(); ++i)
      if (const double s = score(d[i]); s > top) top = s, k = i;
    if (k < cand.size()) best.view = cand[k], best.maps = std::move(maps[k]), best.similarity = top;
    step_out *= 0.5, step_in *= 0.5;
  }
  return best;
}

}  // namespace osop::pipeline
