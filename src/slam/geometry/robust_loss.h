#pragma once

#include <optional>
#include <string_view>

namespace mcoo {

// The robust loss applied to angular residuals. Its scale is an angle: the
// error at which the loss starts to down-weight an observation.
enum class RobustLoss {
  kNone,    // plain least squares, for data already free of outliers
  kHuber,   // quadratic then linear: keeps some pull from large errors
  kCauchy,  // logarithmic: stronger rejection, for loop closures and wide outlier tails
};

std::string_view RobustLossName(RobustLoss loss);                  // "none", "huber", "cauchy"
std::optional<RobustLoss> ParseRobustLoss(std::string_view name);  // inverse of RobustLossName

}  // namespace mcoo
