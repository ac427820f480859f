// Fourier (isotypic) coordinates of a representation: the feature layout the equivariant layers
// work in.
//
// For a representation rho (dim n) with isotypic decomposition rho = Q (⊕_i I_{M_i} ⊗ D_i) Q^T,
// the Fourier coordinates of a row vector x are x_F = x P, with P = Q with its columns reordered
// so that every irrep's block is contiguous and component-major:
//   feature offset(i) + r * M_i + a   is component r (0..d_i-1) of copy a (0..M_i-1) of irrep i.
// In these coordinates rho(g) acts as ⊕_i D_i(g) ⊗ I_{M_i}, so an equivariant W is block diagonal
// over irreps, and each block is sum_l F_il ⊗ C_l with C_l free (M_out_i x M_in_i) matrices:
// for 1-dimensional real irreps (every irrep of C2) a block is one free matrix.
//
// For a multiple of the regular representation (regular^m) P is structured: one |G| x |G|
// change of basis per regular copy followed by a fixed permutation, so to_fourier/from_fourier
// cost O(n |G|) instead of O(n^2). For C2 the per-copy change is the 2 x 2 Hadamard matrix /
// sqrt 2.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <memory>
#include <vector>

#include "autodiff/ops.h"
#include "autodiff/tape.h"
#include "equivariance/representation.h"

namespace symflow::eq {

class FourierBasis {
 public:
  // Cached per representation id.
  static std::shared_ptr<const FourierBasis> of(const Representation& rep);

  const Representation& rep() const { return rep_; }
  int dim() const { return rep_.dim(); }
  int num_irreps() const { return static_cast<int>(mult_.size()); }
  int multiplicity(int i) const { return mult_[i]; }  // M_i
  int irrep_dim(int i) const { return dims_[i]; }     // d_i
  int offset(int i) const { return offset_[i]; }      // first feature of irrep i's block
  // Columns are the Fourier basis vectors in original coordinates (x_F = x P), dim x dim.
  const Eigen::MatrixXd& P() const { return P_; }
  // The representation in Fourier coordinates: P^T rho(g) P (dense; for tests).
  Eigen::MatrixXd fourier_matrix(int g) const;
  // True for regular^m (structured change of basis), copies() = m.
  bool is_regular_multiple() const { return regular_copies_ > 0; }
  int copies() const { return regular_copies_; }

  // x (..., dim) in original coordinates -> (..., dim) in Fourier coordinates, and back.
  template <class T>
  ad::Var<T> to_fourier(ad::Var<T> x) const;
  template <class T>
  ad::Var<T> from_fourier(ad::Var<T> x) const;

 private:
  explicit FourierBasis(const Representation& rep);
  Representation rep_;
  std::vector<int> mult_, dims_, offset_;
  Eigen::MatrixXd P_;
  // Structured path (regular^m): per-copy change of basis Qr (|G| x |G|, columns in per-copy
  // isotypic order) and the permutation between the per-copy and the Fourier layouts.
  int regular_copies_ = 0;
  Eigen::MatrixXd Qr_;
  std::vector<int32_t> to_f_perm_, from_f_perm_;  // gather indices
  std::vector<int8_t> ones_;
  std::vector<float> Pf_, Qrf_;  // float copies of the constants
};

// True if rep is regular^m for some m (as built by multiple(regular(G), m)); sets *m.
bool is_regular_multiple(const Representation& rep, int* m);

}  // namespace symflow::eq
