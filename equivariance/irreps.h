// The real irreducible representations of a finite group, computed (not tabulated), and the
// isotypic decomposition of any representation.
//
// Irreps come from the regular representation: the group average A = (1/|G|) sum_g R(g) M R(g)^T
// of a random symmetric M is a generic symmetric element of the commutant of R, so its
// eigenspaces are single irreducible copies. Each eigenspace is checked to be irreducible by two
// character invariants, (1/|G|) sum chi(g)^2 (the dimension e of the endomorphism algebra: 1 for
// real, 2 for complex, 4 for quaternionic type) and the Frobenius-Schur sum (1/|G|) sum chi(g^2)
// (1, 0, -2 respectively); the pair (e, fs) tells an irreducible subspace from an accidental
// merge of two copies. Eigenspaces with the same character are the same irrep; one representative
// of each class is kept.
//
// Every basis here is canonical, so that the equivariant layers' bases (and with them what a
// checkpoint's coefficients mean) are the same on every standard library, Eigen version and
// instruction set, to rounding:
//  - M is drawn from the portable generator of common/rng.h (no std::*_distribution);
//  - an irrep's basis is not the eigensolver's basis of its eigenspace (any rotation or sign of
//    it) but pivoted Gram-Schmidt of the eigenspace's projections of e_0, e_1, ... in order;
//    one-dimensional irreps are stored as exact +-1;
//  - End_G(D) is spanned by I / sqrt(d) and then pivoted Gram-Schmidt of the group averages of
//    the unit matrices E_rs in order (no nullspace solver);
//  - the copies of the isotypic decomposition are pivoted Gram-Schmidt of the group averages of
//    X = e_j e_r^T in order (no random X): for a signed permutation of C2 they are the sparse
//    vectors (e_j +- e_p(j)) / sqrt 2 and e_j.
// Pivoted Gram-Schmidt takes the largest remaining candidate and breaks exact ties by position,
// so rounding differences cannot change a choice.
#pragma once

#include <Eigen/Dense>
#include <vector>

#include "equivariance/representation.h"

namespace symflow::eq {

enum class IrrepType { kReal = 1, kComplex = 2, kQuaternionic = 4 };
const char* to_string(IrrepType t);

struct Irrep {
  Representation rep;  // dense, dim() = d, orthogonal matrices
  IrrepType type = IrrepType::kReal;
  int endo_dim = 1;  // dimension e of End_G(rep): 1, 2 or 4
  // Orthonormal (Frobenius) basis of End_G(rep), e matrices d x d; endo_basis[0] = I / sqrt(d).
  std::vector<Eigen::MatrixXd> endo_basis;
  int dim() const { return rep.dim(); }
  // Multiplicity in the regular representation: d / e.
  int regular_multiplicity() const { return rep.dim() / endo_dim; }
};

struct IrrepSet {
  std::vector<Irrep> irreps;  // irreps[0] is the trivial representation; then by dimension
};

// The irreps of g (computed once per group and cached in it).
const std::vector<Irrep>& irreps(const GroupPtr& g);

// rho = Q (⊕_i I_{m_i} ⊗ D_i) Q^T: an orthogonal change of basis and the multiplicity of each
// irrep. Columns of Q: irrep i occupies [offset[i], offset[i] + m_i d_i); copy k of irrep i is
// columns offset[i] + k d_i + (0..d_i-1), and Q^T rho(g) Q restricted to it equals D_i(g) exactly
// (to rounding), with D_i the canonical matrices of irreps(g)[i].rep. The copies are chosen by
// pivoted Gram-Schmidt (see above) and stored in the order of the candidate each came from.
struct IsotypicDecomposition {
  Eigen::MatrixXd Q;              // dim x dim, orthogonal
  std::vector<int> multiplicity;  // m_i, one per irrep of the group
  std::vector<int> offset;        // first column of irrep i
};

// Computed once per representation (cached by id()).
const IsotypicDecomposition& isotypic_decomposition(const Representation& rho);

// Multiplicities of each irrep from characters only: m_i = <chi, chi_i> / e_i.
std::vector<int> irrep_multiplicities(const Representation& rho);

}  // namespace symflow::eq
