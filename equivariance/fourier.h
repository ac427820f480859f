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
#include <string>
#include <vector>

#include "autodiff/ops.h"
#include "autodiff/tape.h"
#include "common/fingerprint.h"
#include "equivariance/representation.h"

namespace symflow::eq {

// Basis entries are fingerprinted rounded to this quantum: coarser than the rounding noise of the
// construction (~1e-15), finer than any change that would matter to a float32 network.
inline constexpr double kBasisFingerprintQuantum = 1e-6;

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
  // True for regular^m of C2 whose per-copy change of basis is the normalised Hadamard matrix
  // with a positive invariant column: regular coordinates (t + s)/sqrt2 and (t - s)/sqrt2 of a
  // copy's invariant and sign components t, s (in either order, the sign column of either sign).
  // pointwise_in_regular_basis(x, act) is then exactly ad::c2_linear's activation.
  bool is_c2_hadamard() const { return c2_hadamard_; }
  // 16 hex digits identifying the basis: dim, the (irrep dim, multiplicity, offset) layout and
  // the entries of P rounded to kBasisFingerprintQuantum (their positions and values). Two bases
  // with the same fingerprint give equivariant layers the same function for the same parameters.
  const std::string& fingerprint() const { return fingerprint_; }

  // x (..., dim) in original coordinates -> (..., dim) in Fourier coordinates, and back.
  template <class T>
  ad::Var<T> to_fourier(ad::Var<T> x) const;
  template <class T>
  ad::Var<T> from_fourier(ad::Var<T> x) const;
  // act applied in the regular basis: from_fourier, act, to_fourier, without the final
  // permutation to the exact regular layout (a pointwise act does not care about the order).
  // Regular multiples only (throws otherwise).
  template <class T>
  ad::Var<T> pointwise_in_regular_basis(ad::Var<T> x, ad::Act act) const;

  // y[b, h, :] = sum_j A[h, j] x[b, j, :] for x (R, J m): the per-copy change of basis of a
  // regular multiple as one fused tape op (O(R n |G|), no GEMM with tiny K).
  template <class T>
  struct Mix {
    int J = 0;
    std::vector<T> A;  // J x J, row-major
  };
  // y[:, c] = coef[2c] x[:, idx[2c]] + coef[2c + 1] x[:, idx[2c + 1]]: a change of basis whose
  // matrix has at most two non-zeros in every row and column (every signed permutation
  // representation of C2: a swapped pair becomes (e_i +- e_j)/sqrt2, a fixed entry e_i), applied
  // in O(R n) as one tape op instead of a dense (R, n) x (n, n) GEMM.
  template <class T>
  struct Pairs {
    std::vector<int32_t> idx;
    std::vector<T> coef;
  };
  // True when to_fourier / from_fourier take the Pairs path (not regular, P sparse as above).
  bool is_pairwise() const { return !pairs_to_d_.idx.empty(); }

 private:
  explicit FourierBasis(const Representation& rep);
  Representation rep_;
  std::vector<int> mult_, dims_, offset_;
  Eigen::MatrixXd P_;
  std::string fingerprint_;
  // Structured path (regular^m): per-copy change of basis Qr (|G| x |G|, columns in per-copy
  // isotypic order) and the permutation between the per-copy and the Fourier layouts.
  int regular_copies_ = 0;
  bool c2_hadamard_ = false;
  Eigen::MatrixXd Qr_;
  // Layouts of a regular multiple: true regular (c |G| + h), element-major "hc" (h m + c), and
  // Fourier (m j + c, j over (irrep i, component r, copy-in-regular k)).
  std::vector<int32_t> hc_from_true_, true_from_hc_;  // gather indices
  std::vector<int8_t> ones_;
  std::vector<float> Pf_;     // float copy of P (dense path)
  Mix<float> mixf_, mixf_t_;  // A = per-copy Fourier -> regular, and its transpose
  Mix<double> mixd_, mixd_t_;
  template <class T>
  const Mix<T>& mix(bool transpose) const;
  // x P (to_fourier) and x P^T (from_fourier) when P has <= 2 non-zeros per row and column.
  Pairs<float> pairs_to_f_, pairs_from_f_;
  Pairs<double> pairs_to_d_, pairs_from_d_;
  template <class T>
  const Pairs<T>& pairs(bool from) const;
};

// True if rep is regular^m for some m (as built by multiple(regular(G), m)); sets *m.
bool is_regular_multiple(const Representation& rep, int* m);

}  // namespace symflow::eq
