#include "equivariance/rep_json.h"

#include <Eigen/Dense>
#include <cmath>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <vector>

#include "equivariance/signed_perm.h"

namespace symflow::eq {
namespace {

using json = nlohmann::json;

[[noreturn]] void bad(const std::string& where, const std::string& what) {
  throw std::invalid_argument(where + ": " + what);
}

// A JSON value's type for error messages: "a string", "the number 5", ...
std::string describe(const json& v) {
  if (v.is_number() || v.is_boolean()) {
    std::string s = v.dump();
    if (s.size() > 40) s = s.substr(0, 37) + "...";
    return std::string("the ") + v.type_name() + " " + s;
  }
  if (v.is_null()) return "null";
  const std::string t = v.type_name();
  return (t[0] == 'a' || t[0] == 'o' ? "an " : "a ") + t;
}

// The member `key` of object `j` (which must exist).
const json& member(const json& j, const char* key, const std::string& where) {
  if (!j.is_object()) bad(where, "expected an object, got " + describe(j));
  if (!j.contains(key)) bad(where + "." + key, "missing");
  return j.at(key);
}

std::string as_string(const json& v, const std::string& where) {
  if (!v.is_string()) bad(where, "expected a string, got " + describe(v));
  return v.get<std::string>();
}

// An integer in [lo, hi]; a float (even 1.0), a string or an integer out of range is refused
// (converting 1e30 to int would be undefined behaviour).
int as_int(const json& v, const std::string& where, const char* expected, int64_t lo, int64_t hi) {
  if (v.is_number_unsigned() && v.get<uint64_t>() <= static_cast<uint64_t>(hi) &&
      static_cast<int64_t>(v.get<uint64_t>()) >= lo)
    return static_cast<int>(v.get<uint64_t>());
  if (v.is_number_integer() && !v.is_number_unsigned() && v.get<int64_t>() >= lo &&
      v.get<int64_t>() <= hi)
    return static_cast<int>(v.get<int64_t>());
  bad(where, std::string("expected ") + expected + ", got " + describe(v));
}

// A list of at most max_len integers in [lo, hi].
std::vector<int> int_list(const json& v, const std::string& where, const char* expected, int64_t lo,
                          int64_t hi, size_t max_len) {
  if (!v.is_array()) bad(where, std::string("expected ") + expected + ", got " + describe(v));
  if (v.size() > max_len)
    bad(where,
        "has " + std::to_string(v.size()) + " entries, more than " + std::to_string(max_len));
  std::vector<int> out;
  out.reserve(v.size());
  for (size_t i = 0; i < v.size(); ++i)
    out.push_back(as_int(v[i], where + "[" + std::to_string(i) + "]", expected, lo, hi));
  return out;
}

// A list of square matrices [[row, ...], ...] of finite numbers, every row of the same length.
std::vector<Eigen::MatrixXd> matrices_from_json(const json& list, const std::string& where) {
  if (!list.is_array() || list.empty())
    bad(where, "expected a non-empty list of matrices, got " + describe(list));
  std::vector<Eigen::MatrixXd> mats;
  for (size_t k = 0; k < list.size(); ++k) {
    const std::string w = where + "[" + std::to_string(k) + "]";
    const json& rows = list[k];
    if (!rows.is_array() || rows.empty() || !rows[0].is_array())
      bad(w, "expected a non-empty square matrix (rows of numbers), got " + describe(rows));
    const size_t n = rows.size();
    if (n > static_cast<size_t>(kMaxJsonMatrixSize))
      bad(w, "is " + std::to_string(n) + " x " + std::to_string(n) + ", larger than " +
                 std::to_string(kMaxJsonMatrixSize) + " x " + std::to_string(kMaxJsonMatrixSize));
    Eigen::MatrixXd M(n, n);
    for (size_t r = 0; r < n; ++r) {
      const json& row = rows[r];
      if (!row.is_array())
        bad(w, "row " + std::to_string(r) + " is not a list of numbers but " + describe(row));
      if (row.size() != n)
        bad(w, "ragged rows or not square (row " + std::to_string(r) + " has " +
                   std::to_string(row.size()) + " entries, the matrix has " + std::to_string(n) +
                   " rows)");
      for (size_t c = 0; c < n; ++c) {
        const json& x = row[c];
        if (!x.is_number() || !std::isfinite(x.get<double>()))
          bad(w + "[" + std::to_string(r) + "][" + std::to_string(c) + "]",
              "expected a finite number, got " + describe(x));
        M(r, c) = x.get<double>();
      }
    }
    mats.push_back(M);
  }
  return mats;
}

GroupPtr group_from_json(const json& g, int max_order, const std::string& where) {
  const std::string w = where + ": group";
  if (g.is_string()) {
    try {
      return group_by_name(g.get<std::string>(), max_order);
    } catch (const std::invalid_argument& e) {
      bad(w, e.what());
    }
  }
  if (!g.is_object()) bad(w, "expected a name or an object, got " + describe(g));
  const std::string name = g.contains("name") ? as_string(g.at("name"), w + ".name") : "G";
  if (g.contains("permutations")) {
    const json& list = g.at("permutations");
    const char* expected = "a list of permutations (lists of integers)";
    if (!list.is_array() || list.empty() || !list[0].is_array())
      bad(w + ".permutations", std::string("expected ") + expected + ", got " + describe(list));
    const size_t n = list[0].size();
    std::vector<std::vector<int>> gens;
    for (size_t k = 0; k < list.size(); ++k)
      gens.push_back(int_list(list[k], w + ".permutations[" + std::to_string(k) + "]",
                              "a permutation (a list of point indices)", 0,
                              n == 0 ? 0 : int64_t(n) - 1, kMaxJsonPermutationSize));
    try {
      return Group::from_permutations(name, gens, max_order);
    } catch (const std::invalid_argument& e) {
      bad(w + ".permutations", e.what());
    }
  }
  if (g.contains("matrices")) {
    const std::vector<Eigen::MatrixXd> mats = matrices_from_json(g.at("matrices"), w + ".matrices");
    try {
      return Group::from_matrices(name, mats, max_order);
    } catch (const std::invalid_argument& e) {
      bad(w + ".matrices", e.what());
    }
  }
  bad(w, "needs \"permutations\" or \"matrices\"");
}

// Refuses a named representation larger than `limits` before building it.
void check_rep_size(const GroupPtr& G, int64_t dim, bool signed_perm, const RepLimits& limits,
                    const std::string& where) {
  const double order = G->order(), d = double(dim);
  if (dim > limits.max_dim)
    bad(where, "dimension " + std::to_string(dim) + " is above the limit of " +
                   std::to_string(limits.max_dim));
  if ((signed_perm ? order * d : order * d * d) > double(limits.max_entries) ||
      (!signed_perm && order * G->num_generators() * d * d * d > limits.max_dense_work))
    bad(where, "a representation of dimension " + std::to_string(dim) + " of " + G->name() +
                   " (order " + std::to_string(G->order()) + ") is too large to build");
}

// One entry of "reps": signed permutations, matrices or a string of the syntax.
Representation rep_from_json(const GroupPtr& G, const std::string& name, const json& r,
                             const std::map<std::string, Representation>& named,
                             const std::string& w, const RepLimits& limits) {
  if (r.is_object() && r.contains("signed_perms")) {
    const json& list = r.at("signed_perms");
    if (!list.is_array()) bad(w + ".signed_perms", "expected a list, got " + describe(list));
    std::vector<SignedPerm> gens;
    for (size_t k = 0; k < list.size(); ++k) {
      const std::string wk = w + ".signed_perms[" + std::to_string(k) + "]";
      const json& perm = member(list[k], "perm", wk);
      if (!perm.is_array() || perm.empty())
        bad(wk + ".perm", "expected a non-empty list of integers, got " + describe(perm));
      check_rep_size(G, int64_t(perm.size()), true, limits, wk + ".perm");
      SignedPerm p;
      p.perm = int_list(perm, wk + ".perm", "a list of integers (source indices)", 0,
                        int64_t(perm.size()) - 1, perm.size());
      if (list[k].contains("sign")) {
        for (int s :
             int_list(list[k].at("sign"), wk + ".sign", "a list of +1/-1", -1, 1, perm.size())) {
          if (s == 0) bad(wk + ".sign", "has a 0; every sign is +1 or -1");
          p.sign.push_back(static_cast<int8_t>(s));
        }
      } else {
        p.sign.assign(p.perm.size(), 1);
      }
      p.validate(wk);
      gens.push_back(p);
    }
    return signed_permutation(G, gens, name);
  }
  if (r.is_object() && r.contains("matrices")) {
    std::vector<Eigen::MatrixXd> mats = matrices_from_json(r.at("matrices"), w + ".matrices");
    check_rep_size(G, mats[0].rows(), false, limits, w + ".matrices");
    return Representation::from_generators(G, mats, name);
  }
  if (r.is_string())
    return parse_representation(G, r.get<std::string>(), named, limits).renamed(name);
  bad(w, "needs \"signed_perms\", \"matrices\" or a string, got " + describe(r));
}

std::map<std::string, Representation> reps_from_json(const GroupPtr& G, const json& reps,
                                                     const std::string& where,
                                                     const RepLimits& limits) {
  if (!reps.is_object()) bad(where + ": reps", "expected an object, got " + describe(reps));
  std::map<std::string, Representation> named;
  // Generators first, then the strings of the syntax (in name order), so that a string can use
  // any representation given by generators.
  std::vector<json::const_iterator> order;
  for (auto it = reps.begin(); it != reps.end(); ++it)
    if (!it.value().is_string()) order.push_back(it);
  for (auto it = reps.begin(); it != reps.end(); ++it)
    if (it.value().is_string()) order.push_back(it);
  for (const auto& it : order) {
    const std::string w = where + ": reps." + it.key();
    try {
      named.emplace(it.key(), rep_from_json(G, it.key(), it.value(), named, w, limits));
    } catch (const std::invalid_argument& e) {
      // Errors of the builders and of the syntax do not know the file: name it and the field.
      const std::string m = e.what();
      if (m.rfind(where + ":", 0) == 0) throw;
      bad(w, m);
    }
  }
  return named;
}

}  // namespace

CommutantSpec parse_commutant_spec(const std::string& text, const std::string& source,
                                   int max_order, const RepLimits& limits) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for a number like 1e400
    bad(source, e.what());
  }
  if (!j.is_object()) bad(source, "expected a JSON object, got " + describe(j));
  if (!j.contains("group")) bad(source, "missing \"group\"");
  CommutantSpec spec;
  spec.group = group_from_json(j.at("group"), max_order, source);
  if (j.contains("reps")) spec.reps = reps_from_json(spec.group, j.at("reps"), source, limits);
  auto text_of = [&](const char* key) {
    return j.contains(key) ? as_string(j.at(key), source + ": " + key) : std::string();
  };
  spec.in = text_of("in");
  spec.out = text_of("out");
  spec.method = text_of("method");
  return spec;
}

}  // namespace symflow::eq
