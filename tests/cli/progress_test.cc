#include "cli/progress.h"

#include <sstream>

#include <gtest/gtest.h>

namespace mcoo::cli {
namespace {

TEST(ProgressBar, DrawsOnlyWhenEnabled) {
  std::ostringstream quiet;
  {
    ProgressBar bar("render", 10, quiet, /*enabled=*/false);
    for (size_t i = 0; i <= 10; ++i) bar.Update(i);
  }
  EXPECT_TRUE(quiet.str().empty());

  std::ostringstream terminal;
  {
    ProgressBar bar("render", 4, terminal, /*enabled=*/true);
    bar.Update(2);
    bar.Update(9);  // clamped to the total
    bar.Finish();
  }
  const std::string text = terminal.str();
  EXPECT_EQ(text.front(), '\r');
  EXPECT_NE(text.find("render ["), std::string::npos) << text;
  EXPECT_NE(text.find(" 50% 2/4"), std::string::npos) << text;
  EXPECT_NE(text.find("100% 4/4"), std::string::npos) << text;
  EXPECT_EQ(text.back(), '\n');
  // Finishing twice (explicitly, then by the destructor) ends the line once.
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1);
}

}  // namespace
}  // namespace mcoo::cli
