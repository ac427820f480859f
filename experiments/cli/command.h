// Sub-commands of the `symflow` program register themselves here, one file each
// (cli/cmd_<name>.cc):
//
//   static symflow::cli::Register reg("commutant", [](CLI::App& app) {
//     auto* cmd = app.add_subcommand("commutant", "Solve for an equivariant weight basis");
//     ... cmd->callback([=] { ... });
//   });
//
// A callback reports failure by throwing; main() prints the message and exits with status 1.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

namespace symflow::cli {

using Setup = std::function<void(CLI::App&)>;

inline std::vector<std::pair<std::string, Setup>>& registry() {
  static std::vector<std::pair<std::string, Setup>> r;
  return r;
}

struct Register {
  Register(std::string name, Setup setup) { registry().emplace_back(std::move(name), std::move(setup)); }
};

}  // namespace symflow::cli
