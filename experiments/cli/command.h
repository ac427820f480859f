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
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/dist.h"

namespace symflow::cli {

using Setup = std::function<void(CLI::App&)>;

inline std::vector<std::pair<std::string, Setup>>& registry() {
  static std::vector<std::pair<std::string, Setup>> r;
  return r;
}

struct Register {
  Register(std::string name, Setup setup) { registry().emplace_back(std::move(name), std::move(setup)); }
};

// The processes this program runs as: MPI_COMM_WORLD under mpirun / srun (a build with MPI),
// else dist::serial(). main() sets it before any sub-command runs.
inline dist::Comm*& world_ptr() {
  static dist::Comm* w = &dist::serial();
  return w;
}
inline dist::Comm& world() { return *world_ptr(); }

// OpenMP threads for each process when the user sets none: the machine's cores shared by the
// ranks on it (under MPI), or `fallback` (one process).
int default_threads(int fallback);

// `--set key=value` options -> a JSON object of TrainConfig overrides: numbers and true/false as
// such, anything else a string. Throws std::invalid_argument naming an item without '=' or with
// an empty key.
nlohmann::json parse_overrides(const std::vector<std::string>& items);

}  // namespace symflow::cli
