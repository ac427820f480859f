// The `symflow` command-line program: collect, train, eval, reproduce, render, mirror-check,
// commutant. Each sub-command lives in its own cli/cmd_<name>.cc.
#include <algorithm>
#include <cstdio>
#include <exception>

#include "experiments/cli/command.h"

int main(int argc, char** argv) {
  CLI::App app{"symflow: symmetry-constrained flow-matching robot policies"};
  app.require_subcommand(1);
  auto& reg = symflow::cli::registry();
  std::sort(reg.begin(), reg.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  for (auto& [name, setup] : reg) setup(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "symflow: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
