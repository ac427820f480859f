// Commutant solve times: each method on representations of growing size.
// Usage: bench_equivariance_commutant [--quick]
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>

#include "equivariance/commutant.h"
#include "equivariance/rep_parser.h"

using namespace symflow::eq;

namespace {

void row(const char* group, const Representation& in, const Representation& out,
         CommutantMethod m) {
  const long long N = static_cast<long long>(in.dim()) * out.dim();
  CommutantBasis b = solve_commutant(in, out, m);
  // The residual check itself costs a sparse product; skip it for the largest bases.
  double res = N <= (1ll << 22) ? max_constraint_residual(in, out, b) : -1;
  std::printf("| %-4s | %-26s | %-18s | %9lld | %-10s | %8d | %9.2e | %9.4f |\n", group,
              in.name().c_str(), out.name().c_str(), N, to_string(m), b.size(), res, b.seconds);
  std::fflush(stdout);
}

// A task-like C2 reflection on n entries: swap the two halves, negate every third pair.
Representation task_rep(const GroupPtr& G, int n) {
  SignedPerm p = SignedPerm::identity(n);
  for (int i = 0; i < n / 2; ++i) {
    p.perm[i] = i + n / 2;
    p.perm[i + n / 2] = i;
    p.sign[i] = p.sign[i + n / 2] = (i % 3 == 0) ? -1 : 1;
  }
  return signed_permutation(G, {p}, "signed_perm" + std::to_string(n));
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  const bool big = argc > 1 && std::strcmp(argv[1], "--big") == 0;
  if (big) {
    // SPQR on larger signed-permutation constraints only (N = 65536 and 262144).
    std::printf(
        "| G | rho_in | rho_out | N = n_in n_out | method | dim | max residual | seconds |\n");
    std::printf("|---|---|---|---|---|---|---|---|\n");
    for (int n : {256, 512}) {
      auto r = task_rep(c2(), n);
      row("C2", r, r, CommutantMethod::kSparse);
    }
    return 0;
  }
  std::printf(
      "| G | rho_in | rho_out | N = n_in n_out | method | dim | max residual | seconds |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  auto C2 = c2();
  auto D4 = dihedral(4);
  // Small: every method.
  for (auto m : {CommutantMethod::kDense, CommutantMethod::kSparse, CommutantMethod::kStructured}) {
    auto r = multiple(regular(C2), 16);
    row("C2", r, r, m);  // N = 1024
  }
  for (auto m : {CommutantMethod::kDense, CommutantMethod::kSparse, CommutantMethod::kStructured}) {
    auto in = parse_representation(D4, "regular^2+defining+irrep4");
    auto out = parse_representation(D4, "regular^2+irrep4^2");
    row("D4", in, out, m);
  }
  // SPQR on signed permutations: N = 4096 and beyond.
  for (int n : {64, 96, 128}) {
    if (quick && n > 64) break;
    auto r = task_rep(C2, n);
    row("C2", r, r, CommutantMethod::kSparse);
    row("C2", r, r, CommutantMethod::kStructured);
  }
  // The widths of the equivariant layers: structured (orbit) basis of regular-C2 multiples.
  for (int w : {256, 512, 1024}) {
    auto r = multiple(regular(C2), w / 2);
    row("C2", r, r, CommutantMethod::kStructured);
  }
  // The isotypic (dense change-of-basis) structured method at moderate size.
  {
    auto in = parse_representation(D4, "regular^8+irrep4^4");
    auto out = parse_representation(D4, "regular^8");
    Representation ind =
        change_basis(in, Eigen::MatrixXd::Identity(in.dim(), in.dim()), "dense(" + in.name() + ")");
    row("D4", ind, out, CommutantMethod::kStructured);
  }
  return 0;
}
