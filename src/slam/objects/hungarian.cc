#include "slam/objects/hungarian.h"

#include <limits>

namespace mcoo::objects {

std::vector<int> SolveAssignment(const Eigen::MatrixXd& cost) {
  const int rows = static_cast<int>(cost.rows());
  const int cols = static_cast<int>(cost.cols());
  std::vector<int> assignment(static_cast<size_t>(rows), -1);
  if (rows == 0 || cols == 0) return assignment;
  // The method needs rows <= columns: transpose otherwise.
  const bool transposed = rows > cols;
  const Eigen::MatrixXd a = transposed ? Eigen::MatrixXd(cost.transpose()) : cost;
  const int n = static_cast<int>(a.rows());
  const int m = static_cast<int>(a.cols());
  const double inf = std::numeric_limits<double>::infinity();
  // 1-based potentials u (rows), v (columns); column_row[j] = row matched to column j.
  std::vector<double> u(n + 1, 0.0), v(m + 1, 0.0);
  std::vector<int> column_row(m + 1, 0), way(m + 1, 0);
  for (int i = 1; i <= n; ++i) {
    column_row[0] = i;
    int j0 = 0;
    std::vector<double> min_slack(m + 1, inf);
    std::vector<bool> used(m + 1, false);
    do {
      used[j0] = true;
      const int i0 = column_row[j0];
      double delta = inf;
      int j1 = 0;
      for (int j = 1; j <= m; ++j) {
        if (used[j]) continue;
        const double reduced = a(i0 - 1, j - 1) - u[i0] - v[j];
        if (reduced < min_slack[j]) {
          min_slack[j] = reduced;
          way[j] = j0;
        }
        if (min_slack[j] < delta) {
          delta = min_slack[j];
          j1 = j;
        }
      }
      for (int j = 0; j <= m; ++j) {
        if (used[j]) {
          u[column_row[j]] += delta;
          v[j] -= delta;
        } else {
          min_slack[j] -= delta;
        }
      }
      j0 = j1;
    } while (column_row[j0] != 0);
    // Augment along the alternating path.
    do {
      const int j1 = way[j0];
      column_row[j0] = column_row[j1];
      j0 = j1;
    } while (j0 != 0);
  }
  for (int j = 1; j <= m; ++j) {
    if (column_row[j] == 0) continue;
    const int row = column_row[j] - 1;
    const int col = j - 1;
    if (transposed) {
      assignment[static_cast<size_t>(col)] = row;
    } else {
      assignment[static_cast<size_t>(row)] = col;
    }
  }
  return assignment;
}

std::vector<int> MaximizeAssignment(const Eigen::MatrixXd& score, double min_score) {
  // Pairs below the threshold cost as much as leaving the row unassigned, so
  // they never displace a good pair.
  Eigen::MatrixXd cost = -score;
  for (int i = 0; i < cost.rows(); ++i) {
    for (int j = 0; j < cost.cols(); ++j) {
      if (score(i, j) < min_score) cost(i, j) = 0.0;
    }
  }
  std::vector<int> assignment = SolveAssignment(cost);
  for (size_t i = 0; i < assignment.size(); ++i) {
    const int j = assignment[i];
    if (j >= 0 && score(static_cast<int>(i), j) < min_score) assignment[i] = -1;
  }
  return assignment;
}

}  // namespace mcoo::objects
