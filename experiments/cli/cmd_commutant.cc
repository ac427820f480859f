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
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "equivariance/commutant.h"
#include "equivariance/group.h"
#include "equivariance/rep_parser.h"
#include "experiments/cli/command.h"

namespace {

namespace eq = symflow::eq;
using json = nlohmann::json;

struct CommutantArgs {
  std::string group, in, out, method = "auto", json_path;
  int max_order = eq::Group::kDefaultMaxOrder;
};

eq::GroupPtr group_from_json(const json& g, int max_order, const std::string& where) {
  if (g.is_string()) return eq::group_by_name(g.get<std::string>());
  if (!g.is_object()) throw std::invalid_argument(where + ".group: expected a name or an object");
  const std::string name = g.value("name", std::string("G"));
  if (g.contains("permutations"))
    return eq::Group::from_permutations(
        name, g.at("permutations").get<std::vector<std::vector<int>>>(), max_order);
  if (g.contains("matrices")) {
    std::vector<Eigen::MatrixXd> mats;
    for (const auto& m : g.at("matrices")) {
      auto rows = m.get<std::vector<std::vector<double>>>();
      Eigen::MatrixXd M(rows.size(), rows.empty() ? 0 : rows[0].size());
      for (size_t r = 0; r < rows.size(); ++r) {
        if (rows[r].size() != static_cast<size_t>(M.cols()))
          throw std::invalid_argument(where + ".group.matrices: ragged rows");
        for (size_t c = 0; c < rows[r].size(); ++c) M(r, c) = rows[r][c];
      }
      mats.push_back(M);
    }
    return eq::Group::from_matrices(name, mats, max_order);
  }
  throw std::invalid_argument(where + ".group: needs \"permutations\" or \"matrices\"");
}

// "reps": {"obs": {"signed_perms": [{"perm": [...], "sign": [...]}, ...]}, "R": {"matrices": ...}}
std::map<std::string, eq::Representation> reps_from_json(const eq::GroupPtr& G, const json& reps,
                                                         const std::string& where) {
  std::map<std::string, eq::Representation> named;
  for (auto it = reps.begin(); it != reps.end(); ++it) {
    const std::string w = where + ".reps." + it.key();
    const json& r = it.value();
    if (r.contains("signed_perms")) {
      std::vector<eq::SignedPerm> gens;
      for (const auto& sp : r.at("signed_perms")) {
        eq::SignedPerm p;
        p.perm = sp.at("perm").get<std::vector<int>>();
        for (int s : sp.value("sign", std::vector<int>(p.perm.size(), 1)))
          p.sign.push_back(static_cast<int8_t>(s));
        gens.push_back(p);
      }
      named.emplace(it.key(), eq::signed_permutation(G, gens, it.key()));
    } else if (r.contains("matrices")) {
      std::vector<Eigen::MatrixXd> mats;
      for (const auto& m : r.at("matrices")) {
        auto rows = m.get<std::vector<std::vector<double>>>();
        Eigen::MatrixXd M(rows.size(), rows.empty() ? 0 : rows[0].size());
        for (size_t a = 0; a < rows.size(); ++a)
          for (size_t b = 0; b < rows[a].size(); ++b) M(a, b) = rows[a][b];
        mats.push_back(M);
      }
      named.emplace(it.key(), eq::Representation::from_generators(G, mats, it.key()));
    } else if (r.is_string()) {
      named.emplace(it.key(),
                    eq::parse_representation(G, r.get<std::string>(), named).renamed(it.key()));
    } else {
      throw std::invalid_argument(w + ": needs \"signed_perms\", \"matrices\" or a string");
    }
  }
  return named;
}

void run(const CommutantArgs& a) {
  eq::GroupPtr G;
  std::map<std::string, eq::Representation> named;
  std::string in = a.in, out = a.out, method = a.method;
  if (!a.json_path.empty()) {
    std::ifstream f(a.json_path);
    if (!f) throw std::runtime_error("commutant: cannot open " + a.json_path);
    json j;
    try {
      j = json::parse(f);
    } catch (const std::exception& e) {
      throw std::runtime_error(a.json_path + ": " + e.what());
    }
    if (!j.contains("group")) throw std::invalid_argument(a.json_path + ": missing \"group\"");
    G = group_from_json(j.at("group"), a.max_order, a.json_path);
    if (j.contains("reps")) named = reps_from_json(G, j.at("reps"), a.json_path);
    if (in.empty()) in = j.value("in", std::string());
    if (out.empty()) out = j.value("out", std::string());
    if (a.method == "auto" && j.contains("method")) method = j.at("method").get<std::string>();
  } else {
    if (a.group.empty()) throw std::invalid_argument("commutant: give --group or --json");
    G = eq::group_by_name(a.group);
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
