// The `symflow` program: collect, train, eval, reproduce, render, mirror-check, commutant. Each
// sub-command lives in its own cli/cmd_<name>.cc. Started by mpirun or srun (a build with MPI),
// `reproduce` shares its cells over the ranks and `train` shares each batch (docs/distributed.md).
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <memory>
#include <string>
#include <thread>

#include "common/openmp_wait.h"
#include "experiments/cli/command.h"
#ifdef SYMFLOW_HAVE_MPI
#include "common/mpi.h"
#endif

namespace symflow::cli {

nlohmann::json parse_overrides(const std::vector<std::string>& items) {
  nlohmann::json o = nlohmann::json::object();
  for (const std::string& kv : items) {
    const auto eq = kv.find('=');
    if (eq == std::string::npos || eq == 0)
      throw std::invalid_argument("--set '" + kv + "': expected key=value");
    const std::string v = kv.substr(eq + 1);
    auto j = nlohmann::json::parse(v, nullptr, false);
    o[kv.substr(0, eq)] = !j.is_discarded() && (j.is_number() || j.is_boolean())
                              ? j
                              : nlohmann::json(v);
  }
  return o;
}

int default_threads(int fallback) {
  dist::Comm& w = world();
  if (w.size() == 1) return fallback;
  const int cores = std::max(1, int(std::thread::hardware_concurrency()));
  return std::max(1, cores / std::max(1, w.local_size()));
}

}  // namespace symflow::cli

namespace {

int run(int argc, char** argv) {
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
  symflow::dist::Comm& world = symflow::cli::world();
  const std::string who =
      world.size() > 1 ? "symflow: rank " + std::to_string(world.rank()) + ": " : "symflow: ";
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // Every rank parses the same words: only rank 0 prints the help or the error.
    if (world.rank() != 0) return e.get_exit_code();
    return app.exit(e);
  } catch (const symflow::dist::CollectiveError& e) {
    // Every rank has thrown it: each says its part and all end normally.
    std::fprintf(stderr, "%serror: %s\n", who.c_str(), e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%serror: %s\n", who.c_str(), e.what());
    // This rank alone may have failed: the others may be waiting for it in a collective.
    if (world.size() > 1) world.abort(1);
    return 1;
  } catch (...) {
    std::fprintf(stderr, "%serror: an exception that is not a std::exception\n", who.c_str());
    if (world.size() > 1) world.abort(1);
    return 1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  symflow::default_openmp_wait(argv);
#ifdef SYMFLOW_HAVE_MPI
  std::unique_ptr<symflow::dist::MpiSession> mpi;
  try {
    mpi = std::make_unique<symflow::dist::MpiSession>(&argc, &argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "symflow: error: %s\n", e.what());
    return 1;
  }
  symflow::cli::world_ptr() = &mpi->world();
#endif
  return run(argc, argv);
}
