#include <unistd.h>

#include <iostream>
#include <string>
#include <vector>

#include "cli/app.h"

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  return mcoo::cli::RunMcoo(args, std::cout, std::cerr, isatty(STDERR_FILENO) != 0);
}
