#pragma once
// Exact nearest-neighbour distances to a fixed set of 3-D points: a k-d tree (median splits along the
// node's widest axis, leaves of ≤ 8 points) with branch-and-bound queries. Queries are const and
// thread-safe; the distance returned is the minimum over the points of (p − q).squaredNorm(), the same
// expression a brute-force search evaluates.
#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <limits>
#include <numeric>
#include <vector>

namespace osteomap::internal {

class PointKdTree {
 public:
  PointKdTree() = default;
  explicit PointKdTree(std::vector<Eigen::Vector3d> points) : points_(std::move(points)) {
    if (points_.empty()) return;
    std::vector<std::uint32_t> idx(points_.size());
    std::iota(idx.begin(), idx.end(), 0u);
    nodes_.reserve(2 * points_.size() / kLeaf + 2);
    build(idx, 0, idx.size());
    std::vector<Eigen::Vector3d> sorted(points_.size());
    for (std::size_t i = 0; i < idx.size(); ++i) sorted[i] = points_[idx[i]];
    points_ = std::move(sorted);
  }

  bool empty() const { return points_.empty(); }
  std::size_t size() const { return points_.size(); }

  //! Squared distance from p to the nearest point (infinity when the set is empty).
  double nearest_squared(const Eigen::Vector3d& p) const {
    double best = std::numeric_limits<double>::infinity();
    if (!nodes_.empty()) search(0, p, best);
    return best;
  }

 private:
  static constexpr std::size_t kLeaf = 8;
  struct Node {
    Eigen::Vector3d lo, hi;  // bounding box of the node's points
    std::uint32_t begin = 0, end = 0;
    std::int32_t left = -1, right = -1;
  };

  int build(std::vector<std::uint32_t>& idx, std::size_t b, std::size_t e) {
    const int id = int(nodes_.size());
    nodes_.emplace_back();
    Eigen::Vector3d lo = points_[idx[b]], hi = lo;
    for (std::size_t i = b + 1; i < e; ++i) {
      lo = lo.cwiseMin(points_[idx[i]]);
      hi = hi.cwiseMax(points_[idx[i]]);
    }
    nodes_[std::size_t(id)].lo = lo;
    nodes_[std::size_t(id)].hi = hi;
    nodes_[std::size_t(id)].begin = std::uint32_t(b);
    nodes_[std::size_t(id)].end = std::uint32_t(e);
    if (e - b <= kLeaf) return id;
    int axis = 0;
    (hi - lo).maxCoeff(&axis);
    const std::size_t mid = b + (e - b) / 2;
    std::nth_element(idx.begin() + std::ptrdiff_t(b), idx.begin() + std::ptrdiff_t(mid),
                     idx.begin() + std::ptrdiff_t(e), [&](std::uint32_t x, std::uint32_t y) {
                       const double a = points_[x][axis], c = points_[y][axis];
                       return a < c || (a == c && x < y);
                     });
    const int l = build(idx, b, mid);
    const int r = build(idx, mid, e);
    nodes_[std::size_t(id)].left = l;
    nodes_[std::size_t(id)].right = r;
    return id;
  }

  static double box_squared(const Node& n, const Eigen::Vector3d& p) {
    double d = 0.0;
    for (int a = 0; a < 3; ++a) {
      const double t = p[a] < n.lo[a] ? n.lo[a] - p[a] : p[a] > n.hi[a] ? p[a] - n.hi[a] : 0.0;
      d += t * t;
    }
    return d;
  }

  void search(int id, const Eigen::Vector3d& p, double& best) const {
    const Node& n = nodes_[std::size_t(id)];
    if (n.left < 0) {
      for (std::uint32_t i = n.begin; i < n.end; ++i) best = std::min(best, (p - points_[i]).squaredNorm());
      return;
    }
    const double dl = box_squared(nodes_[std::size_t(n.left)], p),
                 dr = box_squared(nodes_[std::size_t(n.right)], p);
    const int first = dl <= dr ? n.left : n.right, second = dl <= dr ? n.right : n.left;
    const double d1 = std::min(dl, dr), d2 = std::max(dl, dr);
    if (d1 <= best) search(first, p, best);
    if (d2 <= best) search(second, p, best);
  }

  std::vector<Eigen::Vector3d> points_;
  std::vector<Node> nodes_;
};

}  // namespace osteomap::internal
