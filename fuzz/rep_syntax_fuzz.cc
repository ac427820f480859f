// Fuzz target: the representation syntax (equivariance/rep_parser.h), e.g. "(defining*sign)^2+
// irrep3", as given to `symflow commutant --in/--out` and in the "reps" of its JSON files.
//
// Input: byte 0 picks the group (C2 with two named task representations "obs" and "act", C3, D4,
// the Klein four-group, S3, S4, C2 x D3, or C4 from 2 x 2 rotation matrices, whose "defining" is
// stored densely); the remaining bytes are the specification. A rejected specification must be a
// std::invalid_argument (the documented error, naming the position); any other exception, crash,
// hang or sanitizer report is a finding. An accepted one must be a representation within the
// limits whose character at the identity is its dimension, that contains the identity map in its
// commutant, and whose name parses back to the same characters.
#include <Eigen/Dense>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "equivariance/commutant.h"
#include "equivariance/group.h"
#include "equivariance/rep_parser.h"
#include "fuzz/fuzz_util.h"

namespace {

using namespace symflow;

struct Case {
  eq::GroupPtr group;
  std::map<std::string, eq::Representation> named;
};

std::vector<Case> make_cases() {
  std::vector<Case> cases;
  {
    Case c{eq::c2(), {}};
    eq::SignedPerm obs{{2, 3, 0, 1, 4}, {1, -1, 1, -1, -1}}, act{{1, 0, 2}, {1, 1, -1}};
    c.named.emplace("obs", eq::signed_permutation(c.group, {obs}, "obs"));
    c.named.emplace("act", eq::signed_permutation(c.group, {act}, "act"));
    cases.push_back(std::move(c));
  }
  for (const eq::GroupPtr& g : {eq::cyclic(3), eq::dihedral(4), eq::klein_four(), eq::symmetric(3),
                                eq::symmetric(4), eq::direct_product(eq::c2(), eq::dihedral(3))})
    cases.push_back({g, {}});
  Eigen::MatrixXd rot(2, 2);
  rot << 0, -1, 1, 0;
  cases.push_back({eq::Group::from_matrices("C4rot", {rot}), {}});
  return cases;
}

// Limits small enough for tens of thousands of executions per minute; the checks are the same
// code as with the defaults of RepLimits.
const eq::RepLimits kLimits{.max_dim = 2048, .max_entries = 1 << 20, .max_dense_work = 1e6};

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  // One thread: Eigen's OpenMP products would take a second core for nothing (and make
  // executions slower under the sanitizers).
  Eigen::setNbThreads(1);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::vector<Case> cases = make_cases();
  if (size < 1) return 0;
  const Case& c = cases[data[0] % cases.size()];
  const std::string spec(reinterpret_cast<const char*>(data) + 1, size - 1);
  eq::Representation r;
  try {
    r = eq::parse_representation(c.group, spec, c.named, kLimits);
  } catch (const std::invalid_argument& e) {
    fuzz::rejected(e.what());
    return 0;  // rejected with the documented error
  }
  if (!r.valid() || r.group() != c.group) fuzz::finding("no representation of the group");
  if (r.dim() > kLimits.max_dim) fuzz::finding("dimension above the limit");
  if (std::abs(r.character()[0] - r.dim()) > 1e-6) fuzz::finding("chi(e) != dim");
  if (r.dim() > 0 && eq::commutant_dimension(r, r) < 1)
    fuzz::finding("the identity is not in the commutant");
  // The name is the specification normalised (whitespace dropped, "std" as "defining").
  eq::Representation again;
  try {
    again = eq::parse_representation(c.group, r.name(), c.named, kLimits);
  } catch (const std::invalid_argument& e) {
    fuzz::finding("the name '" + r.name() + "' does not parse back: " + e.what());
  }
  if (again.dim() != r.dim() || (again.character() - r.character()).cwiseAbs().maxCoeff() > 1e-6)
    fuzz::finding("the name '" + r.name() + "' parses to another representation");
  return 0;
}
