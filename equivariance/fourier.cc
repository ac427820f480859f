#include "equivariance/fourier.h"

#include <map>
#include <mutex>
#include <stdexcept>

#include "equivariance/irreps.h"

namespace symflow::eq {
namespace {

// Flattens (..., n) to (R, n); returns R.
template <class T>
ad::Var<T> as_rows(ad::Var<T> x, int n, const char* who) {
  const ad::Shape& s = x.shape();
  if (s.rank < 1 || s[s.rank - 1] != n)
    throw std::invalid_argument(std::string(who) + ": input shape " + s.str() +
                                " does not end in the representation dimension " +
                                std::to_string(n));
  if (s.rank == 2) return x;
  return ad::reshape(x, ad::Shape{s.numel() / n, n});
}

template <class T>
ad::Var<T> constant_matrix(ad::Tape<T>& tape, const Eigen::MatrixXd& M,
                           const std::vector<float>& f) {
  // Row-major copy of M in T.
  if constexpr (std::is_same_v<T, float>) {
    return tape.constant(f.data(), ad::Shape{M.rows(), M.cols()});
  } else {
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> R = M;
    return tape.constant(R.data(), ad::Shape{M.rows(), M.cols()});
  }
}

std::vector<float> row_major_float(const Eigen::MatrixXd& M) {
  std::vector<float> f(M.size());
  for (Eigen::Index r = 0; r < M.rows(); ++r)
    for (Eigen::Index c = 0; c < M.cols(); ++c) f[r * M.cols() + c] = static_cast<float>(M(r, c));
  return f;
}

}  // namespace

bool is_regular_multiple(const Representation& rep, int* m) {
  const Group& G = *rep.group();
  const int n = G.order();
  if (!rep.is_signed_perm() || rep.dim() % n != 0) return false;
  const int copies = rep.dim() / n;
  Representation reg = regular(rep.group());
  for (int s : G.generators()) {
    const SignedPerm& p = rep.signed_perm(s);
    const SignedPerm& q = reg.signed_perm(s);
    for (int c = 0; c < copies; ++c)
      for (int h = 0; h < n; ++h)
        if (p.sign[c * n + h] != 1 || p.perm[c * n + h] != c * n + q.perm[h]) return false;
  }
  if (m) *m = copies;
  return true;
}

FourierBasis::FourierBasis(const Representation& rep) : rep_(rep) {
  const auto& irs = irreps(rep.group());
  const int n = rep.dim();
  int m = 0;
  if (eq::is_regular_multiple(rep, &m)) {
    regular_copies_ = m;
    const Representation reg = regular(rep.group());
    const IsotypicDecomposition& dr = isotypic_decomposition(reg);
    Qr_ = dr.Q;
    const int G = rep.group()->order();
    int off = 0;
    for (size_t i = 0; i < irs.size(); ++i) {
      const int d = irs[i].dim(), r_i = dr.multiplicity[i];
      dims_.push_back(d);
      mult_.push_back(m * r_i);
      offset_.push_back(off);
      off += d * m * r_i;
    }
    // Fourier feature (i, r, a = c * r_i + k) <- per-copy feature c * |G| + off_i + k d + r.
    to_f_perm_.assign(n, 0);
    from_f_perm_.assign(n, 0);
    for (size_t i = 0; i < irs.size(); ++i) {
      const int d = dims_[i], r_i = dr.multiplicity[i], M = mult_[i];
      for (int r = 0; r < d; ++r)
        for (int c = 0; c < m; ++c)
          for (int k = 0; k < r_i; ++k) {
            const int a = c * r_i + k;
            const int f = offset_[i] + r * M + a;
            const int pc = c * G + dr.offset[i] + k * d + r;
            to_f_perm_[f] = pc;
            from_f_perm_[pc] = f;
          }
    }
    // The equivalent dense P (for tests and weight_matrix()): column f is e_copy ⊗ Qr column.
    P_ = Eigen::MatrixXd::Zero(n, n);
    for (int f = 0; f < n; ++f) {
      const int pc = to_f_perm_[f], c = pc / G, col = pc % G;
      P_.block(c * G, f, G, 1) = Qr_.col(col);
    }
    Qrf_ = row_major_float(Qr_);
  } else {
    const IsotypicDecomposition& dec = isotypic_decomposition(rep);
    P_ = Eigen::MatrixXd::Zero(n, n);
    int off = 0;
    for (size_t i = 0; i < irs.size(); ++i) {
      const int d = irs[i].dim(), M = dec.multiplicity[i];
      dims_.push_back(d);
      mult_.push_back(M);
      offset_.push_back(off);
      for (int r = 0; r < d; ++r)
        for (int a = 0; a < M; ++a) P_.col(off + r * M + a) = dec.Q.col(dec.offset[i] + a * d + r);
      off += d * M;
    }
    Pf_ = row_major_float(P_);
  }
  ones_.assign(n, 1);
}

std::shared_ptr<const FourierBasis> FourierBasis::of(const Representation& rep) {
  static std::mutex mu;
  static std::map<uint64_t, std::shared_ptr<const FourierBasis>> cache;
  {
    std::lock_guard<std::mutex> lock(mu);
    auto it = cache.find(rep.id());
    if (it != cache.end()) return it->second;
  }
  std::shared_ptr<const FourierBasis> b(new FourierBasis(rep));
  std::lock_guard<std::mutex> lock(mu);
  auto& slot = cache[rep.id()];
  if (!slot) slot = b;
  return slot;
}

Eigen::MatrixXd FourierBasis::fourier_matrix(int g) const {
  return P_.transpose() * rep_.apply(g, P_);
}

template <class T>
ad::Var<T> FourierBasis::to_fourier(ad::Var<T> x) const {
  const ad::Shape shape = x.shape();
  const int n = dim();
  ad::Var<T> rows = as_rows(x, n, "FourierBasis::to_fourier");
  const int64_t R = rows.shape()[0];
  ad::Var<T> y;
  if (is_regular_multiple()) {
    const int G = rep_.group()->order();
    // (R, m |G|) -> (R m, |G|) @ Qr -> per-copy isotypic layout -> Fourier layout.
    ad::Var<T> z = ad::matmul(ad::reshape(rows, ad::Shape{R * regular_copies_, G}),
                              constant_matrix<T>(*x.tape, Qr_, Qrf_));
    y = ad::gather_cols(ad::reshape(z, ad::Shape{R, n}), std::span<const int32_t>(to_f_perm_),
                        std::span<const int8_t>(ones_));
  } else {
    y = ad::matmul(rows, constant_matrix<T>(*x.tape, P_, Pf_));
  }
  return shape.rank == 2 ? y : ad::reshape(y, shape);
}

template <class T>
ad::Var<T> FourierBasis::from_fourier(ad::Var<T> x) const {
  const ad::Shape shape = x.shape();
  const int n = dim();
  ad::Var<T> rows = as_rows(x, n, "FourierBasis::from_fourier");
  const int64_t R = rows.shape()[0];
  ad::Var<T> y;
  if (is_regular_multiple()) {
    const int G = rep_.group()->order();
    ad::Var<T> z = ad::gather_cols(rows, std::span<const int32_t>(from_f_perm_),
                                   std::span<const int8_t>(ones_));
    z = ad::matmul(ad::reshape(z, ad::Shape{R * regular_copies_, G}),
                   constant_matrix<T>(*x.tape, Qr_, Qrf_), false, true);
    y = ad::reshape(z, ad::Shape{R, n});
  } else {
    y = ad::matmul(rows, constant_matrix<T>(*x.tape, P_, Pf_), false, true);
  }
  return shape.rank == 2 ? y : ad::reshape(y, shape);
}

template ad::Var<float> FourierBasis::to_fourier(ad::Var<float>) const;
template ad::Var<double> FourierBasis::to_fourier(ad::Var<double>) const;
template ad::Var<float> FourierBasis::from_fourier(ad::Var<float>) const;
template ad::Var<double> FourierBasis::from_fourier(ad::Var<double>) const;

}  // namespace symflow::eq
