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

// A JSON value's type for error messages: "a string", "the number 5", ...
std::string describe(const json& v) {
  if (v.is_number() || v.is_boolean()) return std::string("the ") + v.type_name() + " " + v.dump();
  if (v.is_null()) return "null";
  const std::string t = v.type_name();
  return (t[0] == 'a' || t[0] == 'o' ? "an " : "a ") + t;
}

// `v` as T, or an error naming the field (`where`) and what was expected.
template <class T>
T as(const json& v, const std::string& where, const char* expected) {
  try {
    return v.get<T>();
  } catch (const json::exception&) {
    throw std::invalid_argument(where + ": expected " + expected + ", got " + describe(v));
  }
}

// The member `key` of object `j` (which must exist).
const json& member(const json& j, const char* key, const std::string& where) {
  if (!j.is_object())
    throw std::invalid_argument(where + ": expected an object, got " + describe(j));
  if (!j.contains(key)) throw std::invalid_argument(where + "." + key + ": missing");
  return j.at(key);
}

// A list of square matrices [[row, ...], ...], every row of the same length.
std::vector<Eigen::MatrixXd> matrices_from_json(const json& list, const std::string& where) {
  if (!list.is_array() || list.empty())
    throw std::invalid_argument(where + ": expected a non-empty list of matrices, got " +
                                describe(list));
  std::vector<Eigen::MatrixXd> mats;
  for (size_t k = 0; k < list.size(); ++k) {
    const std::string w = where + "[" + std::to_string(k) + "]";
    const auto rows =
        as<std::vector<std::vector<double>>>(list[k], w, "a matrix (rows of numbers)");
    if (rows.empty() || rows.size() != rows[0].size())
      throw std::invalid_argument(w + ": expected a non-empty square matrix, got " +
                                  std::to_string(rows.size()) + " rows of " +
                                  std::to_string(rows.empty() ? 0 : rows[0].size()));
    Eigen::MatrixXd M(rows.size(), rows.size());
    for (size_t r = 0; r < rows.size(); ++r) {
      if (rows[r].size() != rows.size())
        throw std::invalid_argument(w + ": ragged rows (row " + std::to_string(r) + " has " +
                                    std::to_string(rows[r].size()) + " entries, row 0 has " +
                                    std::to_string(rows.size()) + ")");
      for (size_t c = 0; c < rows[r].size(); ++c) M(r, c) = rows[r][c];
    }
    mats.push_back(M);
  }
  return mats;
}

eq::GroupPtr group_from_json(const json& g, int max_order, const std::string& where) {
  const std::string w = where + ": group";
  if (g.is_string()) return eq::group_by_name(g.get<std::string>());
  if (!g.is_object())
    throw std::invalid_argument(w + ": expected a name or an object, got " + describe(g));
  const std::string name =
      g.contains("name") ? as<std::string>(g.at("name"), w + ".name", "a string") : "G";
  if (g.contains("permutations"))
    return eq::Group::from_permutations(
        name,
        as<std::vector<std::vector<int>>>(g.at("permutations"), w + ".permutations",
                                          "a list of permutations (lists of integers)"),
        max_order);
  if (g.contains("matrices"))
    return eq::Group::from_matrices(name, matrices_from_json(g.at("matrices"), w + ".matrices"),
                                    max_order);
  throw std::invalid_argument(w + ": needs \"permutations\" or \"matrices\"");
}

// "reps": {"obs": {"signed_perms": [{"perm": [...], "sign": [...]}, ...]}, "R": {"matrices": ...}}
std::map<std::string, eq::Representation> reps_from_json(const eq::GroupPtr& G, const json& reps,
                                                         const std::string& where) {
  if (!reps.is_object())
    throw std::invalid_argument(where + ": reps: expected an object, got " + describe(reps));
  std::map<std::string, eq::Representation> named;
  for (auto it = reps.begin(); it != reps.end(); ++it) {
    const std::string w = where + ": reps." + it.key();
    const json& r = it.value();
    if (r.is_object() && r.contains("signed_perms")) {
      const json& list = r.at("signed_perms");
      if (!list.is_array())
        throw std::invalid_argument(w + ".signed_perms: expected a list, got " + describe(list));
      std::vector<eq::SignedPerm> gens;
      for (size_t k = 0; k < list.size(); ++k) {
        const std::string wk = w + ".signed_perms[" + std::to_string(k) + "]";
        eq::SignedPerm p;
        p.perm =
            as<std::vector<int>>(member(list[k], "perm", wk), wk + ".perm", "a list of integers");
        const std::vector<int> sign =
            list[k].contains("sign")
                ? as<std::vector<int>>(list[k].at("sign"), wk + ".sign", "a list of +1/-1")
                : std::vector<int>(p.perm.size(), 1);
        for (int sg : sign) p.sign.push_back(static_cast<int8_t>(sg == 1 || sg == -1 ? sg : 0));
        p.validate(wk);
        gens.push_back(p);
      }
      named.emplace(it.key(), eq::signed_permutation(G, gens, it.key()));
    } else if (r.is_object() && r.contains("matrices")) {
      named.emplace(it.key(),
                    eq::Representation::from_generators(
                        G, matrices_from_json(r.at("matrices"), w + ".matrices"), it.key()));
    } else if (r.is_string()) {
      named.emplace(it.key(),
                    eq::parse_representation(G, r.get<std::string>(), named).renamed(it.key()));
    } else {
      throw std::invalid_argument(w + ": needs \"signed_perms\", \"matrices\" or a string, got " +
                                  describe(r));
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
    if (!j.is_object())
      throw std::invalid_argument(a.json_path + ": expected a JSON object, got " + describe(j));
    if (!j.contains("group")) throw std::invalid_argument(a.json_path + ": missing \"group\"");
    G = group_from_json(j.at("group"), a.max_order, a.json_path);
    if (j.contains("reps")) named = reps_from_json(G, j.at("reps"), a.json_path);
    auto text = [&](const char* key) {
      return j.contains(key) ? as<std::string>(j.at(key), a.json_path + ": " + key, "a string")
                             : std::string();
    };
    if (in.empty()) in = text("in");
    if (out.empty()) out = text("out");
    if (a.method == "auto" && j.contains("method")) method = text("method");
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
