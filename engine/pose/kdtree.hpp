// A kd-tree over 3-D points (nanoflann), shared by ADD-S and ICP.
#pragma once

#include <Eigen/Core>
#include <nanoflann.hpp>
#include <vector>

namespace osop::pose {

class KdTree {
 public:
  // Keeps a reference to `points`: they must outlive the tree.
  explicit KdTree(const std::vector<Eigen::Vector3d>& points) : cloud_{points}, tree_(3, cloud_, {10}) {
    tree_.buildIndex();
  }
  // Index of the nearest point and the squared distance to it.
  size_t nearest(const Eigen::Vector3d& q, double* squared_distance) const {
    size_t idx = 0;
    nanoflann::KNNResultSet<double> rs(1);
    rs.init(&idx, squared_distance);
    tree_.findNeighbors(rs, q.data(), nanoflann::SearchParams());
    return idx;
  }

 private:
  struct Cloud {
    const std::vector<Eigen::Vector3d>& p;
    size_t kdtree_get_point_count() const { return p.size(); }
    double kdtree_get_pt(size_t i, size_t d) const { return p[i][d]; }
    template <class B>
    bool kdtree_get_bbox(B&) const { return false; }
  };
  Cloud cloud_;
  nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Cloud>, Cloud, 3> tree_;
};

}  // namespace osop::pose
