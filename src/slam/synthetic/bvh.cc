#include "slam/synthetic/bvh.h"

#include <algorithm>
#include <array>
#include <limits>

namespace mcoo::synthetic {
namespace {

constexpr int kBins = 12;
constexpr int kMaxLeafSize = 2;
constexpr float kTraversalCost = 0.3f;
constexpr int kMaxStack = 64;

float SurfaceAreaOf(const Eigen::Vector3f& min, const Eigen::Vector3f& max) {
  const Eigen::Vector3f d = (max - min).cwiseMax(0.0f);
  return 2.0f * (d.x() * d.y() + d.y() * d.z() + d.z() * d.x());
}

// 1/d with exact zeros nudged, so that slab tests never compute 0 * inf.
float SafeInverse(float d) { return 1.0f / (d != 0.0f ? d : 1e-30f); }

}  // namespace

Bvh::Bvh(const std::vector<Primitive>& primitives) {
  const int count = static_cast<int>(primitives.size());
  std::vector<Aabb> bounds(count);
  std::vector<Eigen::Vector3f> centers(count);
  order_.resize(count);
  for (int i = 0; i < count; ++i) {
    bounds[i] = PrimitiveBounds(primitives[i]);
    centers[i] = bounds[i].Center();
    order_[i] = i;
  }
  nodes_.reserve(2 * static_cast<size_t>(std::max(count, 1)));
  if (count == 0) return;
  Build(order_, 0, count, bounds, centers, 1);
  if (nodes_[0].count > 0) {
    // A single leaf: one wide node holding it.
    WideNode root;
    for (int j = 0; j < 4; ++j) root.count[j] = -1;
    root.min_x[0] = nodes_[0].min.x();
    root.min_y[0] = nodes_[0].min.y();
    root.min_z[0] = nodes_[0].min.z();
    root.max_x[0] = nodes_[0].max.x();
    root.max_y[0] = nodes_[0].max.y();
    root.max_z[0] = nodes_[0].max.z();
    root.child[0] = nodes_[0].first_or_right;
    root.count[0] = nodes_[0].count;
    wide_.push_back(root);
  } else {
    wide_.reserve(nodes_.size() / 2 + 1);
    Collapse(0);
  }
}

int Bvh::Collapse(int binary) {
  // Open the largest inner children until there are four.
  std::vector<int> children = {binary + 1, nodes_[binary].first_or_right};
  while (children.size() < 4) {
    int best = -1;
    float best_area = -1.0f;
    for (size_t k = 0; k < children.size(); ++k) {
      const Node& node = nodes_[children[k]];
      if (node.count > 0) continue;
      const float area = SurfaceAreaOf(node.min, node.max);
      if (area > best_area) {
        best_area = area;
        best = static_cast<int>(k);
      }
    }
    if (best < 0) break;
    const int opened = children[best];
    children[best] = opened + 1;
    children.push_back(nodes_[opened].first_or_right);
  }
  const int index = static_cast<int>(wide_.size());
  wide_.emplace_back();
  WideNode node;
  for (int j = 0; j < 4; ++j) {
    node.count[j] = -1;
    node.child[j] = 0;
    node.min_x[j] = node.min_y[j] = node.min_z[j] = 0.0f;
    node.max_x[j] = node.max_y[j] = node.max_z[j] = 0.0f;
  }
  for (size_t j = 0; j < children.size(); ++j) {
    const Node& child = nodes_[children[j]];
    node.min_x[j] = child.min.x();
    node.min_y[j] = child.min.y();
    node.min_z[j] = child.min.z();
    node.max_x[j] = child.max.x();
    node.max_y[j] = child.max.y();
    node.max_z[j] = child.max.z();
    if (child.count > 0) {
      node.child[j] = child.first_or_right;
      node.count[j] = child.count;
    } else {
      node.child[j] = Collapse(children[j]);
      node.count[j] = 0;
    }
  }
  wide_[index] = node;
  return index;
}

int Bvh::Build(std::vector<int>& indices, int begin, int end, const std::vector<Aabb>& bounds,
               const std::vector<Eigen::Vector3f>& centers, int depth) {
  depth_ = std::max(depth_, depth);
  const int node_index = static_cast<int>(nodes_.size());
  nodes_.emplace_back();
  Aabb box;
  Aabb centroid_box;
  for (int i = begin; i < end; ++i) {
    box.Extend(bounds[indices[i]]);
    centroid_box.Extend(centers[indices[i]]);
  }
  nodes_[node_index].min = box.min;
  nodes_[node_index].max = box.max;
  const int count = end - begin;

  // Binned SAH over the widest centroid axis.
  int best_axis = -1;
  int best_split = -1;
  float best_cost = static_cast<float>(count);  // cost of a leaf, in primitive tests
  if (count > kMaxLeafSize) {
    for (int axis = 0; axis < 3; ++axis) {
      const float lo = centroid_box.min[axis];
      const float extent = centroid_box.max[axis] - lo;
      if (extent <= 1e-6f) continue;
      std::array<Aabb, kBins> bin_boxes;
      std::array<int, kBins> bin_counts{};
      for (int i = begin; i < end; ++i) {
        const int bin = std::min(
            kBins - 1, static_cast<int>(kBins * (centers[indices[i]][axis] - lo) / extent));
        bin_boxes[bin].Extend(bounds[indices[i]]);
        ++bin_counts[bin];
      }
      std::array<float, kBins> right_area{};
      std::array<int, kBins> right_count{};
      Aabb accumulated;
      int accumulated_count = 0;
      for (int bin = kBins - 1; bin > 0; --bin) {
        accumulated.Extend(bin_boxes[bin]);
        accumulated_count += bin_counts[bin];
        right_area[bin] = accumulated.SurfaceArea();
        right_count[bin] = accumulated_count;
      }
      Aabb left;
      int left_count = 0;
      const float parent_area = std::max(box.SurfaceArea(), 1e-12f);
      for (int split = 1; split < kBins; ++split) {
        left.Extend(bin_boxes[split - 1]);
        left_count += bin_counts[split - 1];
        if (left_count == 0 || right_count[split] == 0) continue;
        // A node visit (two box tests) costs about a third of a primitive test.
        const float cost = kTraversalCost + (left.SurfaceArea() * left_count +
                                             right_area[split] * right_count[split]) /
                                                parent_area;
        if (cost < best_cost) {
          best_cost = cost;
          best_axis = axis;
          best_split = split;
        }
      }
    }
  }

  int middle = begin;
  if (best_axis >= 0) {
    const float lo = centroid_box.min[best_axis];
    const float extent = centroid_box.max[best_axis] - lo;
    const auto it = std::partition(indices.begin() + begin, indices.begin() + end, [&](int index) {
      const int bin =
          std::min(kBins - 1, static_cast<int>(kBins * (centers[index][best_axis] - lo) / extent));
      return bin < best_split;
    });
    middle = static_cast<int>(it - indices.begin());
  } else if (count > 4 * kMaxLeafSize) {
    // Degenerate centroids (many shapes at one point): split in the middle.
    middle = begin + count / 2;
  }
  if (middle == begin || middle == end) {
    nodes_[node_index].first_or_right = begin;
    nodes_[node_index].count = count;
    return node_index;
  }
  Build(indices, begin, middle, bounds, centers, depth + 1);
  const int right = Build(indices, middle, end, bounds, centers, depth + 1);
  nodes_[node_index].first_or_right = right;
  nodes_[node_index].count = 0;
  return node_index;
}

bool Bvh::Intersect(const std::vector<Primitive>& primitives, const Ray& ray, float t_max,
                    Hit* hit) const {
  if (wide_.empty()) return false;
  const float ix = SafeInverse(ray.direction.x());
  const float iy = SafeInverse(ray.direction.y());
  const float iz = SafeInverse(ray.direction.z());
  const float ox = -ray.origin.x() * ix;
  const float oy = -ray.origin.y() * iy;
  const float oz = -ray.origin.z() * iz;
  float nearest = t_max;
  bool found = false;
  // Pending nodes with their entry distances, nearest on top.
  int stack[kMaxStack];
  float stack_t[kMaxStack];
  int top = 0;
  stack[top] = 0;
  stack_t[top++] = 0.0f;
  Hit candidate;
  while (top > 0) {
    --top;
    if (stack_t[top] >= nearest) continue;
    const WideNode& node = wide_[stack[top]];
    // Slab tests of the four children (the loops vectorize).
    float t_near[4];
    float t_far[4];
    for (int j = 0; j < 4; ++j) {
      const float x0 = node.min_x[j] * ix + ox;
      const float x1 = node.max_x[j] * ix + ox;
      const float y0 = node.min_y[j] * iy + oy;
      const float y1 = node.max_y[j] * iy + oy;
      const float z0 = node.min_z[j] * iz + oz;
      const float z1 = node.max_z[j] * iz + oz;
      t_near[j] =
          std::max(std::max(std::min(x0, x1), std::min(y0, y1)), std::max(std::min(z0, z1), 0.0f));
      t_far[j] = std::min(std::min(std::max(x0, x1), std::max(y0, y1)),
                          std::min(std::max(z0, z1), nearest));
    }
    // Leaves first (they may shorten the search), then inner children.
    int inner[4];
    float inner_t[4];
    int inner_count = 0;
    for (int j = 0; j < 4; ++j) {
      if (node.count[j] < 0 || !(t_near[j] <= t_far[j])) continue;
      if (node.count[j] == 0) {
        inner[inner_count] = node.child[j];
        inner_t[inner_count++] = t_near[j];
        continue;
      }
      for (int i = 0; i < node.count[j]; ++i) {
        const int index = order_[node.child[j] + i];
        if (IntersectPrimitive(primitives[index], ray, nearest, &candidate)) {
          nearest = candidate.t;
          *hit = candidate;
          hit->primitive = index;
          found = true;
        }
      }
    }
    // Push the farthest first so that the nearest is visited next.
    for (int a = 1; a < inner_count; ++a) {
      for (int b = a; b > 0 && inner_t[b - 1] < inner_t[b]; --b) {
        std::swap(inner_t[b - 1], inner_t[b]);
        std::swap(inner[b - 1], inner[b]);
      }
    }
    for (int k = 0; k < inner_count; ++k) {
      if (inner_t[k] >= nearest || top >= kMaxStack) continue;
      stack[top] = inner[k];
      stack_t[top++] = inner_t[k];
    }
  }
  return found;
}

}  // namespace mcoo::synthetic
