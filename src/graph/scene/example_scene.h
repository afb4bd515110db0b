#pragma once

// A small, deterministic scene graph with every node and edge type: roads
// with intersections, labelled ellipsoid objects with embeddings, sessions
// of keyframes with odometry/covisibility/loop edges, observations,
// open-vocabulary segments and point chunks. Shared by tests, benchmarks and
// demos so that each does not invent its own.

#include <cstdint>
#include <string>
#include <vector>

#include "graph/scene/scene_graph.h"

namespace mcoo {

struct ExampleSceneOptions {
  // Seeds ids and all random values.
  uint64_t seed = 1;
  // Sessions driving the same road (>= 1).
  int sessions = 1;
  // Keyframes per session (>= 2), one every 1 m along the road.
  int keyframes_per_session = 20;
  // Road segments in a row, joined by intersections (>= 1).
  int road_segments = 2;
  // Objects along the road (>= 0).
  int objects = 8;
  // Open-vocabulary segments, one per object while objects last (>= 0).
  int segments = 4;
  // Map points per keyframe chunk (>= 0).
  int points_per_keyframe = 30;
  // Embedding size for objects and segments; 0 for none.
  int embedding_dimension = 16;
  // Name recorded as the embedding model.
  std::string embedding_model = "example-clip";

  // Throws InputError naming the violated constraint.
  void Check() const;
};

// The class labels objects and points use, in order.
const std::vector<std::string>& ExampleLabels();

SceneGraph MakeExampleScene(const ExampleSceneOptions& options = {});

// `count` unit vectors of `dimension` drawn around `clusters` random centres
// (a Gaussian mixture on the sphere, like CLIP embeddings of object crops:
// crops of one class cluster, classes spread). `spread` is the per-axis noise
// relative to the centre's norm per axis; the mean cosine to the centre is
// about 1 / sqrt(1 + spread^2). Row-major, count x dimension.
std::vector<float> ClusteredEmbeddings(size_t count, int dimension, int clusters, double spread,
                                       uint64_t seed);

}  // namespace mcoo
