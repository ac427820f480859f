// `symflow commutant`: solve for an equivariant weight basis and report its dimension, the
// largest constraint residual, the method and the time.
//
//   symflow commutant --group D4 --in "regular^4+trivial^2" --out "regular^2" --method sparse
//   symflow commutant --json spec.json
//
// The representation syntax is that of equivariance/rep_parser.h; the JSON format is in
// docs/equivariance.md.
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "equivariance/commutant.h"
#include "equivariance/group.h"
#include "equivariance/rep_json.h"
#include "equivariance/rep_parser.h"
#include "experiments/cli/command.h"

namespace {

namespace eq = symflow::eq;

struct CommutantArgs {
  std::string group, in, out, method = "auto", json_path;
  int max_order = eq::Group::kDefaultMaxOrder;
};

void run(const CommutantArgs& a) {
  eq::GroupPtr G;
  std::map<std::string, eq::Representation> named;
  std::string in = a.in, out = a.out, method = a.method;
  if (!a.json_path.empty()) {
    std::ifstream f(a.json_path);
    if (!f) throw std::runtime_error("commutant: cannot open " + a.json_path);
    std::stringstream text;
    text << f.rdbuf();
    eq::CommutantSpec spec = eq::parse_commutant_spec(text.str(), a.json_path, a.max_order);
    G = spec.group;
    named = std::move(spec.reps);
    if (in.empty()) in = spec.in;
    if (out.empty()) out = spec.out;
    if (a.method == "auto" && !spec.method.empty()) method = spec.method;
  } else {
    if (a.group.empty()) throw std::invalid_argument("commutant: give --group or --json");
    G = eq::group_by_name(a.group, a.max_order);
  }
  if (in.empty() || out.empty())
    throw std::invalid_argument(
        "commutant: both --in and --out (or \"in\"/\"out\" in JSON) are needed");
  eq::Representation rin = eq::parse_representation(G, in, named);
  eq::Representation rout = eq::parse_representation(G, out, named);
  std::printf("group %s (order %d), in %s (dim %d), out %s (dim %d)\n", G->name().c_str(),
              G->order(), rin.name().c_str(), rin.dim(), rout.name().c_str(), rout.dim());
  std::printf("character formula: dim = %d\n", eq::commutant_dimension(rin, rout));
  std::vector<eq::CommutantMethod> methods;
  if (method == "all")
    methods = {eq::CommutantMethod::kDense, eq::CommutantMethod::kSparse,
               eq::CommutantMethod::kStructured};
  else
    methods = {eq::commutant_method_from_string(method)};
  for (auto m : methods) {
    eq::CommutantBasis b = eq::solve_commutant(rin, rout, m);
    const double res = eq::max_constraint_residual(rin, rout, b);
    std::printf("method %-10s  dim %8d  max residual %.3e  time %.4f s\n", eq::to_string(b.method),
                b.size(), res, b.seconds);
  }
}

symflow::cli::Register reg("commutant", [](CLI::App& app) {
  auto args = std::make_shared<CommutantArgs>();
  auto* cmd =
      app.add_subcommand("commutant", "Solve for an equivariant weight basis (the commutant)");
  cmd->add_option("--group", args->group, "Group: C2, C<n>, D<n>, K4, S<n>, products like C2xC2");
  cmd->add_option("--in", args->in, "Input representation, e.g. \"regular^4+trivial^2\"");
  cmd->add_option("--out", args->out, "Output representation");
  cmd->add_option("--method", args->method, "auto, dense, sparse, structured or all")
      ->check(CLI::IsMember({"auto", "dense", "sparse", "structured", "all"}));
  cmd->add_option("--json", args->json_path, "JSON file with group, reps, in, out (see docs)");
  cmd->add_option("--max-order", args->max_order, "Largest group the generators may close to");
  cmd->callback([args] { run(*args); });
});

}  // namespace
