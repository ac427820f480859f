// The `symflow` command-line program: collect, train, eval, reproduce, render, mirror-check,
// commutant. Each sub-command lives in its own cli/cmd_<name>.cc.
#include <algorithm>
#include <cstdio>
#include <exception>
#include <string>

#include "experiments/cli/command.h"

int main(int argc, char** argv) {
  CLI::App app{"symflow: symmetry-constrained flow-matching robot policies"};
  app.require_subcommand(1);
  auto& reg = symflow::cli::registry();
  std::sort(reg.begin(), reg.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  for (auto& [name, setup] : reg) setup(app);
  // A first word that is no sub-command: say so (CLI11 would only say one is required).
  if (argc >= 2 && argv[1][0] != '-') {
    const std::string first = argv[1];
    std::string names;
    bool known = false;
    for (const auto& [name, setup] : reg) {
      known = known || name == first;
      names += (names.empty() ? "" : ", ") + name;
    }
    if (!known) {
      std::fprintf(stderr, "symflow: error: unknown sub-command '%s' (sub-commands: %s)\n",
                   first.c_str(), names.c_str());
      return 2;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "symflow: error: %s\n", e.what());
    return 1;
  } catch (...) {
    std::fprintf(stderr, "symflow: error: an exception that is not a std::exception\n");
    return 1;
  }
  return 0;
}
