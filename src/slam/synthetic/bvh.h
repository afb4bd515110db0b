#pragma once

#include <cstdint>
#include <vector>

#include "slam/synthetic/shapes.h"

namespace mcoo::synthetic {

// A bounding volume hierarchy over primitives, so that a ray tests a few
// dozen boxes instead of every primitive of the street: built as a binary
// tree (binned surface-area heuristic), then collapsed into a 4-wide tree
// whose four child boxes are tested together (SIMD-friendly layout).
class Bvh {
 public:
  Bvh() = default;
  // Builds over `primitives`; queries must pass the same, unchanged vector.
  explicit Bvh(const std::vector<Primitive>& primitives);

  // The nearest hit closer than `t_max`; fills `hit` (with the primitive
  // index) and returns true when there is one.
  bool Intersect(const std::vector<Primitive>& primitives, const Ray& ray, float t_max,
                 Hit* hit) const;

  // Nodes of the binary tree (the wide tree has about a third as many).
  size_t node_count() const { return nodes_.size(); }
  // The depth of the deepest leaf (for tests and statistics).
  int depth() const { return depth_; }

 private:
  struct Node {
    Eigen::Vector3f min;
    int32_t first_or_right = 0;  // leaf: first index into order_; inner: right child
    Eigen::Vector3f max;
    int32_t count = 0;  // leaf: primitive count; inner: 0 (left child = next node)
  };

  // Four children's boxes in structure-of-arrays form.
  struct WideNode {
    float min_x[4], min_y[4], min_z[4];
    float max_x[4], max_y[4], max_z[4];
    int32_t child[4];  // inner: wide node index; leaf: first index into order_
    int32_t count[4];  // 0: inner child; > 0: leaf primitive count; -1: empty slot
  };

  int Build(std::vector<int>& indices, int begin, int end, const std::vector<Aabb>& bounds,
            const std::vector<Eigen::Vector3f>& centers, int depth);
  // Collapses binary node `binary` (an inner node) into wide nodes; returns the index.
  int Collapse(int binary);

  std::vector<Node> nodes_;
  std::vector<WideNode> wide_;
  std::vector<int> order_;
  int depth_ = 0;
};

}  // namespace mcoo::synthetic
