#include "slam/geometry/robust_loss.h"

namespace mcoo {

std::string_view RobustLossName(RobustLoss loss) {
  switch (loss) {
    case RobustLoss::kNone:
      return "none";
    case RobustLoss::kHuber:
      return "huber";
    case RobustLoss::kCauchy:
      return "cauchy";
  }
  return "none";
}

std::optional<RobustLoss> ParseRobustLoss(std::string_view name) {
  for (RobustLoss loss : {RobustLoss::kNone, RobustLoss::kHuber, RobustLoss::kCauchy}) {
    if (RobustLossName(loss) == name) return loss;
  }
  return std::nullopt;
}

}  // namespace mcoo
