// The commutant solver: an orthonormal basis of the equivariant linear maps
//   Hom_G(rho_in, rho_out) = { W (dim_out x dim_in) : rho_out(s) W = W rho_in(s) for every
//   generator s }.
//
// Three methods that span the same subspace:
//  - kDense:      nullspace of the stacked constraint K_s = I ⊗ rho_out(s) - rho_in(s)^T ⊗ I
//                 (vec is column-major) by an Eigen SVD; O(N^3) for N = dim_in * dim_out.
//  - kSparse:     the same constraint as a cholmod_sparse; SuiteSparseQR factorises K^T = Q R and
//                 the trailing N - rank columns of Q span the nullspace. Signed permutations give
//                 at most two non-zeros per row, so N of several thousands is cheap.
//  - kStructured: signed permutations: the exact +-1 orbit basis (the group acts on index pairs;
//                 orbits with a consistent sign give one basis element each, normalised by
//                 1/sqrt(|orbit|)); otherwise the isotypic basis Q_out (⊕_i E_ab ⊗ F_il) Q_in^T
//                 with F_il an orthonormal basis of End_G(D_i) and free multiplicity blocks E_ab.
//  - kAuto:       kStructured.
// The basis is stored sparse (an N x k matrix whose column j is vec(B_j)), so the orbit basis of
// a 1024-wide regular-C2 layer (524288 elements, 2 non-zeros each) fits.
#pragma once

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <memory>
#include <string>

#include "equivariance/representation.h"

namespace symflow::eq {

enum class CommutantMethod { kAuto, kDense, kSparse, kStructured };
const char* to_string(CommutantMethod m);
// "auto", "dense", "sparse", "structured"; throws std::invalid_argument otherwise.
CommutantMethod commutant_method_from_string(const std::string& s);

struct CommutantBasis {
  int dim_in = 0, dim_out = 0;
  CommutantMethod method = CommutantMethod::kAuto;  // the method that produced it
  // (dim_out * dim_in) x size(); column j is vec(B_j), column-major: entry (r, c) of B_j is row
  // c * dim_out + r. Columns are orthonormal.
  Eigen::SparseMatrix<double> basis;
  double seconds = 0;  // solve time

  int size() const { return static_cast<int>(basis.cols()); }
  Eigen::MatrixXd element(int j) const;                     // B_j, dim_out x dim_in
  Eigen::MatrixXd combine(const Eigen::VectorXd& c) const;  // sum_j c_j B_j
  Eigen::VectorXd project(const Eigen::MatrixXd& W) const;  // c_j = <B_j, W>
  Eigen::MatrixXd dense() const { return Eigen::MatrixXd(basis); }
};

// Solves afresh (no cache).
CommutantBasis solve_commutant(const Representation& in, const Representation& out,
                               CommutantMethod method = CommutantMethod::kAuto);
// Cached per (in.id(), out.id(), method); thread-safe.
std::shared_ptr<const CommutantBasis> commutant_basis(
    const Representation& in, const Representation& out,
    CommutantMethod method = CommutantMethod::kAuto);

// (1/|G|) sum_g chi_in(g) chi_out(g), rounded: the dimension every method must return.
int commutant_dimension(const Representation& in, const Representation& out);

// Largest |rho_out(s) B_j - B_j rho_in(s)| over generators s and basis elements j.
double max_constraint_residual(const Representation& in, const Representation& out,
                               const CommutantBasis& b);

// The orthogonal projection onto the commutant: (1/|G|) sum_g rho_out(g) W rho_in(g)^T.
Eigen::MatrixXd group_average(const Representation& in, const Representation& out,
                              const Eigen::MatrixXd& W);

// Largest principal angle (radians) between the spans of two matrices with orthonormal columns;
// pi/2 if the column counts differ.
double max_principal_angle(const Eigen::MatrixXd& U, const Eigen::MatrixXd& V);

// Dense nullspace of the stacked constraint (the kDense core), orthonormal columns.
Eigen::MatrixXd dense_commutant_nullspace(const Representation& in, const Representation& out);

// The constraint matrix, stacked over generators: (n_gen * N) x N, N = dim_in * dim_out.
Eigen::SparseMatrix<double> commutant_constraint(const Representation& in,
                                                 const Representation& out);

}  // namespace symflow::eq
