// The commutant solver: three methods, the character formula, the group-average projection
// (verified with Ceres as an independent least-squares optimizer), the cache.
#include "equivariance/commutant.h"

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include "common/rng.h"
#include "equivariance/irreps.h"
#include "equivariance/rep_parser.h"

namespace symflow::eq {
namespace {

struct PairCase {
  const char* group;
  const char* in;
  const char* out;
};

// Mixed representations: regular multiples, irreps of every type present, defining, tensors.
const std::vector<PairCase> kCases = {
    {"C2", "regular^2+sign+trivial", "regular+sign^2"},
    {"C2", "sign*regular+trivial", "sign^3"},
    {"C3", "regular+irrep1", "defining^2+trivial"},
    {"D4", "regular+irrep4+irrep1", "defining+irrep4^2"},
    {"K4", "regular+irrep2", "irrep3^2+irrep1+defining"},
    {"S3", "regular+irrep2", "defining+irrep1^2"},
};

TEST(Commutant, ThreeMethodsSpanTheSameSubspace) {
  for (const auto& c : kCases) {
    auto G = group_by_name(c.group);
    auto in = parse_representation(G, c.in);
    auto out = parse_representation(G, c.out);
    const int expect = commutant_dimension(in, out);
    EXPECT_GT(expect, 0);
    // Character formula evaluated directly.
    double chi = 0;
    for (int g = 0; g < G->order(); ++g) chi += in.character()[g] * out.character()[g];
    EXPECT_NEAR(chi / G->order(), expect, 1e-9);
    std::vector<Eigen::MatrixXd> spans;
    for (auto m :
         {CommutantMethod::kDense, CommutantMethod::kSparse, CommutantMethod::kStructured}) {
      CommutantBasis b = solve_commutant(in, out, m);
      SCOPED_TRACE(std::string(c.group) + " " + c.in + " -> " + c.out + " " + to_string(m));
      EXPECT_EQ(b.size(), expect);
      EXPECT_LT(max_constraint_residual(in, out, b), 1e-10);
      Eigen::MatrixXd B = b.dense();
      EXPECT_LT(
          (B.transpose() * B - Eigen::MatrixXd::Identity(b.size(), b.size())).cwiseAbs().maxCoeff(),
          1e-10);
      spans.push_back(B);
    }
    EXPECT_LT(max_principal_angle(spans[0], spans[1]), 1e-8) << c.group;
    EXPECT_LT(max_principal_angle(spans[0], spans[2]), 1e-8) << c.group;
  }
}

TEST(Commutant, PrincipalAngleDetectsDifferentSubspaces) {
  // Guard against a vacuous angle test: C2 regular->regular vs regular->sign-twisted differ.
  auto G = c2();
  auto r = regular(G);
  auto a = solve_commutant(r, r, CommutantMethod::kDense).dense();
  auto b = solve_commutant(tensor(r, sign(G)), r, CommutantMethod::kDense).dense();
  ASSERT_EQ(a.cols(), b.cols());
  EXPECT_GT(max_principal_angle(a, b), 0.1);
}

TEST(Commutant, OrbitBasisIsExactPlusMinusOne) {
  auto G = dihedral(4);
  auto in = parse_representation(G, "regular^2+defining");
  auto out = parse_representation(G, "regular+defining*irrep2");
  CommutantBasis b = solve_commutant(in, out, CommutantMethod::kStructured);
  for (int k = 0; k < b.basis.outerSize(); ++k) {
    double first = -1;
    for (Eigen::SparseMatrix<double>::InnerIterator it(b.basis, k); it; ++it) {
      if (first < 0) first = std::abs(it.value());
      EXPECT_DOUBLE_EQ(std::abs(it.value()), first);  // +-1/sqrt(|orbit|)
    }
  }
  EXPECT_EQ(max_constraint_residual(in, out, b), 0.0);
}

// Least squares min_c || sum_k c_k B_k - X ||^2 solved by Ceres.
class ProjectionCost : public ceres::CostFunction {
 public:
  ProjectionCost(const Eigen::MatrixXd& B, const Eigen::VectorXd& x) : B_(B), x_(x) {
    set_num_residuals(static_cast<int>(B.rows()));
    mutable_parameter_block_sizes()->push_back(static_cast<int>(B.cols()));
  }
  bool Evaluate(double const* const* p, double* residuals, double** jac) const override {
    Eigen::Map<const Eigen::VectorXd> c(p[0], B_.cols());
    Eigen::Map<Eigen::VectorXd>(residuals, B_.rows()) = B_ * c - x_;
    if (jac && jac[0])
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
          jac[0], B_.rows(), B_.cols()) = B_;
    return true;
  }

 private:
  Eigen::MatrixXd B_;
  Eigen::VectorXd x_;
};

TEST(Commutant, CeresProjectionEqualsGroupAverage) {
  symflow::Rng rng(7);
  for (const auto& c : kCases) {
    auto G = group_by_name(c.group);
    auto in = parse_representation(G, c.in);
    auto out = parse_representation(G, c.out);
    auto b = commutant_basis(in, out);
    Eigen::MatrixXd X(out.dim(), in.dim());
    for (Eigen::Index i = 0; i < X.size(); ++i) X.data()[i] = symflow::standard_normal(rng);
    Eigen::MatrixXd B = b->dense();
    std::vector<double> coef(b->size(), 0.0);
    ceres::Problem problem;
    problem.AddResidualBlock(new ProjectionCost(B, Eigen::Map<Eigen::VectorXd>(X.data(), X.size())),
                             nullptr, coef.data());
    ceres::Solver::Options opts;
    opts.linear_solver_type = ceres::DENSE_QR;
    opts.function_tolerance = 1e-16;
    opts.gradient_tolerance = 1e-16;
    opts.parameter_tolerance = 1e-16;
    // The problem is linear: a huge trust region makes Levenberg-Marquardt a Gauss-Newton step.
    opts.initial_trust_region_radius = 1e14;
    opts.max_trust_region_radius = 1e16;
    ceres::Solver::Summary summary;
    ceres::Solve(opts, &problem, &summary);
    ASSERT_TRUE(summary.IsSolutionUsable()) << summary.BriefReport();
    Eigen::MatrixXd Wc = b->combine(Eigen::Map<Eigen::VectorXd>(coef.data(), coef.size()));
    Eigen::MatrixXd Wa = group_average(in, out, X);
    EXPECT_LT((Wc - Wa).cwiseAbs().maxCoeff(), 1e-9) << c.group << " " << c.in;
    EXPECT_GT(Wa.norm(), 0.1);  // the projection is not trivially zero
    EXPECT_LT(equivariance_residual(in, out, Wa), 1e-12);
    EXPECT_GT(equivariance_residual(in, out, X), 1e-3);  // X itself is not equivariant
  }
}

TEST(Commutant, CacheReturnsTheSameObject) {
  auto G = klein_four();
  auto r = regular(G);
  auto a = commutant_basis(r, r);
  auto b = commutant_basis(r, r);
  EXPECT_EQ(a.get(), b.get());
  auto c = commutant_basis(r, regular(G));  // a different representation object
  EXPECT_NE(a.get(), c.get());
  EXPECT_EQ(a->size(), 4);
}

TEST(Commutant, SparseHandlesLargeSignedPermutations) {
  // C2 acting on 48 entries as a task-like signed permutation: swap halves, negate some.
  auto G = c2();
  const int n = 32;
  SignedPerm p = SignedPerm::identity(n);
  for (int i = 0; i < n; ++i) {
    p.perm[i] = (i + n / 2) % n;
    p.sign[i] = (i % 3 == 0) ? -1 : 1;
  }
  // Make it an involution: sign of i and its partner must multiply to +1 (s_i s_{p(i)} = 1).
  for (int i = n / 2; i < n; ++i) p.sign[i] = p.sign[i - n / 2];
  auto rho = signed_permutation(G, {p}, "task");
  auto sp = solve_commutant(rho, rho, CommutantMethod::kSparse);
  auto st = solve_commutant(rho, rho, CommutantMethod::kStructured);
  EXPECT_EQ(sp.size(), n * n / 2);
  EXPECT_LT(max_principal_angle(sp.dense(), st.dense()), 1e-8);
}

}  // namespace
}  // namespace symflow::eq
