// Groups, representations, characters, irreps and the isotypic decomposition.
#include "equivariance/group.h"

#include <gtest/gtest.h>

#include <cmath>

#include "equivariance/commutant.h"
#include "equivariance/irreps.h"
#include "equivariance/rep_parser.h"
#include "equivariance/representation.h"

namespace symflow::eq {
namespace {

TEST(Group, OrdersOfBuiltIns) {
  EXPECT_EQ(c2()->order(), 2);
  EXPECT_EQ(cyclic(5)->order(), 5);
  EXPECT_EQ(dihedral(4)->order(), 8);
  EXPECT_EQ(dihedral(3)->order(), 6);
  EXPECT_EQ(klein_four()->order(), 4);
  EXPECT_EQ(symmetric(3)->order(), 6);
  EXPECT_EQ(symmetric(4)->order(), 24);
  EXPECT_EQ(direct_product(c2(), cyclic(3))->order(), 6);
  EXPECT_EQ(group_by_name("D4xC2")->order(), 16);
}

TEST(Group, TableIsAGroup) {
  for (const auto& G : {dihedral(4), symmetric(3), direct_product(klein_four(), c2())}) {
    const int n = G->order();
    for (int a = 0; a < n; ++a) {
      EXPECT_EQ(G->mul(a, G->inv(a)), 0);
      for (int b = 0; b < n; ++b)
        for (int c = 0; c < n; ++c) ASSERT_EQ(G->mul(G->mul(a, b), c), G->mul(a, G->mul(b, c)));
    }
    for (int e = 1; e < n; ++e) {
      EXPECT_LT(G->parent(e), e);
      EXPECT_EQ(G->mul(G->generator(G->parent_generator(e)), G->parent(e)), e);
    }
  }
}

TEST(Group, NonClosingGeneratorsFailWithMessage) {
  // Two "generic" rotations of the plane generate an infinite group.
  double a = 1.0;
  Eigen::MatrixXd R(2, 2);
  R << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
  try {
    Group::from_matrices("rot1", {R}, 100);
    FAIL() << "expected an exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("do not close within 100"), std::string::npos) << e.what();
  }
}

TEST(Group, FromMatricesMatchesDihedral) {
  Eigen::MatrixXd r(2, 2), f(2, 2);
  r << 0, -1, 1, 0;
  f << 1, 0, 0, -1;
  auto G = Group::from_matrices("D4m", {r, f});
  EXPECT_EQ(G->order(), 8);
  EXPECT_EQ(irreps(G).size(), 5u);
}

TEST(Representation, RejectsNonHomomorphismNamingElement) {
  auto G = cyclic(3);
  // A reflection is not an image of a generator of order 3.
  Eigen::MatrixXd F(2, 2);
  F << 1, 0, 0, -1;
  try {
    Representation::from_generators(G, {F}, "bad");
    FAIL();
  } catch (const std::invalid_argument& e) {
    std::string m = e.what();
    EXPECT_NE(m.find("not a homomorphism"), std::string::npos) << m;
    EXPECT_NE(m.find("element"), std::string::npos) << m;
  }
  Eigen::MatrixXd S(1, 1);
  S << 2.0;
  EXPECT_THROW(Representation::from_generators(c2(), {S}, "scaled"), std::invalid_argument);
  SignedPerm p = SignedPerm::identity(3);
  p.perm = {1, 2, 0};  // order 3, not an involution
  EXPECT_THROW(signed_permutation(c2(), {p}), std::invalid_argument);
}

TEST(Representation, RegularCharacterAndTensor) {
  auto G = dihedral(4);
  auto R = regular(G);
  EXPECT_EQ(R.dim(), 8);
  EXPECT_DOUBLE_EQ(R.character()[0], 8);
  for (int g = 1; g < 8; ++g) EXPECT_DOUBLE_EQ(R.character()[g], 0);
  auto D = defining(G);
  auto T = tensor(D, D);
  for (int g = 0; g < 8; ++g)
    EXPECT_NEAR(T.character()[g], D.character()[g] * D.character()[g], 1e-12);
  // Homomorphism of the built matrices on all pairs.
  for (int a = 0; a < 8; ++a)
    for (int b = 0; b < 8; ++b)
      EXPECT_LT((T.matrix(a) * T.matrix(b) - T.matrix(G->mul(a, b))).cwiseAbs().maxCoeff(), 1e-12);
}

struct IrrepCase {
  const char* group;
  int count;
  std::vector<int> dims;
  std::vector<int> endo;
};

TEST(Irreps, ComputedIrrepsMatchKnownTables) {
  const std::vector<IrrepCase> cases = {
      {"C2", 2, {1, 1}, {1, 1}},
      {"C3", 2, {1, 2}, {1, 2}},  // one complex-type 2-dim real irrep
      {"C4", 3, {1, 1, 2}, {1, 1, 2}},
      {"D4", 5, {1, 1, 1, 1, 2}, {1, 1, 1, 1, 1}},
      {"K4", 4, {1, 1, 1, 1}, {1, 1, 1, 1}},
      {"S3", 3, {1, 1, 2}, {1, 1, 1}},
  };
  for (const auto& c : cases) {
    auto G = group_by_name(c.group);
    const auto& irs = irreps(G);
    ASSERT_EQ(static_cast<int>(irs.size()), c.count) << c.group;
    for (int i = 0; i < c.count; ++i) {
      EXPECT_EQ(irs[i].dim(), c.dims[i]) << c.group << " irrep " << i;
      EXPECT_EQ(irs[i].endo_dim, c.endo[i]) << c.group << " irrep " << i;
      // Orthogonality of characters: <chi_i, chi_j> = e_i delta_ij.
      for (int j = 0; j < c.count; ++j)
        EXPECT_NEAR(Representation::character_inner(irs[i].rep, irs[j].rep),
                    i == j ? irs[i].endo_dim : 0, 1e-9);
    }
    EXPECT_TRUE((irs[0].rep.character().array() == 1).all()) << "irrep0 must be trivial";
  }
}

TEST(Irreps, QuaternionTypeOfQ8) {
  // The quaternion group Q8 from 4x4 real matrices of left multiplication by i and j.
  Eigen::MatrixXd I(4, 4), J(4, 4);
  I << 0, -1, 0, 0, 1, 0, 0, 0, 0, 0, 0, -1, 0, 0, 1, 0;
  J << 0, 0, -1, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, -1, 0, 0;
  auto G = Group::from_matrices("Q8", {I, J});
  ASSERT_EQ(G->order(), 8);
  const auto& irs = irreps(G);
  ASSERT_EQ(irs.size(), 5u);
  EXPECT_EQ(irs[4].dim(), 4);
  EXPECT_EQ(irs[4].type, IrrepType::kQuaternionic);
  EXPECT_EQ(irs[4].endo_basis.size(), 4u);
}

TEST(Isotypic, ChangeOfBasisBlockDiagonalises) {
  auto G = dihedral(4);
  auto rho = parse_representation(G, "regular + defining*irrep1 + trivial^2");
  const auto& dec = isotypic_decomposition(rho);
  const auto& irs = irreps(G);
  const int n = rho.dim();
  EXPECT_LT((dec.Q.transpose() * dec.Q - Eigen::MatrixXd::Identity(n, n)).cwiseAbs().maxCoeff(),
            1e-10);
  auto m = irrep_multiplicities(rho);
  // Trivial multiplicity = dimension of the invariant vectors, computed independently.
  EXPECT_EQ(m[0], dense_commutant_nullspace(trivial(G), rho).cols());
  EXPECT_GE(m[0], 3);  // one in regular, the two trivials
  int total = 0;
  for (size_t i = 0; i < irs.size(); ++i) total += m[i] * irs[i].dim();
  EXPECT_EQ(total, n);
  for (int g = 0; g < G->order(); ++g) {
    Eigen::MatrixXd B = dec.Q.transpose() * rho.matrix(g) * dec.Q;
    Eigen::MatrixXd expect = Eigen::MatrixXd::Zero(n, n);
    for (size_t i = 0; i < irs.size(); ++i)
      for (int k = 0; k < dec.multiplicity[i]; ++k) {
        int o = dec.offset[i] + k * irs[i].dim();
        expect.block(o, o, irs[i].dim(), irs[i].dim()) = irs[i].rep.matrix(g);
      }
    EXPECT_LT((B - expect).cwiseAbs().maxCoeff(), 1e-9) << "element " << g;
  }
}

TEST(Parser, SyntaxAndErrors) {
  auto G = dihedral(4);
  EXPECT_EQ(parse_representation(G, "regular^4+trivial^2").dim(), 34);
  EXPECT_EQ(parse_representation(G, " (defining * irrep4)^2 ").dim(), 16);
  EXPECT_THROW(parse_representation(G, "regular^"), std::invalid_argument);
  EXPECT_THROW(parse_representation(G, "regullar"), std::invalid_argument);
  EXPECT_THROW(parse_representation(G, "irrep9"), std::invalid_argument);
  EXPECT_THROW(parse_representation(G, "(regular"), std::invalid_argument);
  EXPECT_EQ(parse_representation(c2(), "sign^3").character()[1], -3);
}

}  // namespace
}  // namespace symflow::eq
