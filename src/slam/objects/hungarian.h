#pragma once

#include <vector>

#include <Eigen/Core>

namespace mcoo::objects {

// Minimum-cost assignment of rows to columns of a rectangular cost matrix
// (Hungarian method with potentials, O(n^2 m)). Returns, per row, the
// assigned column or -1 (when there are more rows than columns). Every
// column is used at most once; the total cost over assigned rows is minimal.
std::vector<int> SolveAssignment(const Eigen::MatrixXd& cost);

// Maximum-score assignment keeping only pairs with score >= min_score; pairs
// below are left unassigned (-1).
std::vector<int> MaximizeAssignment(const Eigen::MatrixXd& score, double min_score);

}  // namespace mcoo::objects
