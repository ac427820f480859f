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
    // A[h, j] = Qr[h, column of per-copy Fourier coordinate j], j ordered (i, r, k).
    Eigen::MatrixXd A(G, G);
    int off = 0, j = 0;
    for (size_t i = 0; i < irs.size(); ++i) {
      const int d = irs[i].dim(), r_i = dr.multiplicity[i];
      dims_.push_back(d);
      mult_.push_back(m * r_i);
      offset_.push_back(off);
      off += d * m * r_i;
      for (int r = 0; r < d; ++r)
        for (int k = 0; k < r_i; ++k) A.col(j++) = Qr_.col(dr.offset[i] + k * d + r);
    }
    // Fourier feature m j + c is component r of copy a = k m + c of irrep i.
    P_ = Eigen::MatrixXd::Zero(n, n);
    for (int jj = 0; jj < G; ++jj)
      for (int c = 0; c < m; ++c)
        for (int h = 0; h < G; ++h) P_(c * G + h, m * jj + c) = A(h, jj);
    hc_from_true_.assign(n, 0);
    true_from_hc_.assign(n, 0);
    for (int c = 0; c < m; ++c)
      for (int h = 0; h < G; ++h) {
        hc_from_true_[h * m + c] = c * G + h;
        true_from_hc_[c * G + h] = h * m + c;
      }
    mixf_.J = mixf_t_.J = mixd_.J = mixd_t_.J = G;
    for (int h = 0; h < G; ++h)
      for (int jj = 0; jj < G; ++jj) {
        mixd_.A.push_back(A(h, jj));
        mixd_t_.A.push_back(A(jj, h));
        mixf_.A.push_back(static_cast<float>(A(h, jj)));
        mixf_t_.A.push_back(static_cast<float>(A(jj, h)));
      }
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
  if (regular_copies_ == 0) {
    // Column c of P (to_fourier) and row r of P (from_fourier) as at most two (index, coef).
    auto build = [&](bool from) {
      Pairs<double> p;
      for (int c = 0; c < n; ++c) {
        int k = 0;
        for (int r = 0; r < n; ++r) {
          const double v = from ? P_(c, r) : P_(r, c);
          if (std::abs(v) < 1e-14) continue;
          if (++k > 2) return Pairs<double>{};
          p.idx.push_back(r);
          p.coef.push_back(v);
        }
        for (; k < 2; ++k) {  // unused slot: coefficient 0
          p.idx.push_back(c);
          p.coef.push_back(0.0);
        }
      }
      return p;
    };
    Pairs<double> to = build(false), from = build(true);
    if (!to.idx.empty() && !from.idx.empty()) {
      pairs_to_d_ = to;
      pairs_from_d_ = from;
      auto to_float = [](const Pairs<double>& d) {
        Pairs<float> f;
        f.idx = d.idx;
        for (double v : d.coef) f.coef.push_back(static_cast<float>(v));
        return f;
      };
      pairs_to_f_ = to_float(to);
      pairs_from_f_ = to_float(from);
    }
  }
  if (regular_copies_ > 0 && mixd_.J == 2 && num_irreps() == 2) {
    const std::vector<double>& A = mixd_.A;  // A[h * 2 + j]: regular h from Fourier j
    const double h = std::sqrt(0.5), tol = 1e-12;
    c2_hadamard_ = std::abs(A[0] - h) < tol && std::abs(A[2] - h) < tol &&
                   std::abs(std::abs(A[1]) - h) < tol && std::abs(A[1] + A[3]) < tol;
  }
  ones_.assign(n, 1);
  Fingerprint f;
  f.add("symflow-fourier-basis-v1").add(n).add(num_irreps());
  for (int i = 0; i < num_irreps(); ++i) f.add(dims_[i]).add(mult_[i]).add(offset_[i]);
  // The entries that round to non-zero, with their positions (zeros are implied by the count).
  int64_t nnz = 0;
  for (int c = 0; c < n; ++c)
    for (int r = 0; r < n; ++r) {
      const int64_t q = Fingerprint::quantize(P_(r, c), kBasisFingerprintQuantum);
      if (q == 0) continue;
      f.add(int64_t(c) * n + r).add(q);
      ++nnz;
    }
  fingerprint_ = f.add(nnz).hex();
}

template <>
const FourierBasis::Mix<float>& FourierBasis::mix<float>(bool transpose) const {
  return transpose ? mixf_t_ : mixf_;
}
template <>
const FourierBasis::Mix<double>& FourierBasis::mix<double>(bool transpose) const {
  return transpose ? mixd_t_ : mixd_;
}

template <>
const FourierBasis::Pairs<float>& FourierBasis::pairs<float>(bool from) const {
  return from ? pairs_from_f_ : pairs_to_f_;
}
template <>
const FourierBasis::Pairs<double>& FourierBasis::pairs<double>(bool from) const {
  return from ? pairs_from_d_ : pairs_to_d_;
}

namespace {

// Backward of apply_pairs: dx[b, idx[2c + s]] += coef[2c + s] dy[b, c] (rows are independent,
// so threads never share a row of dx).
template <class T>
void pairs_backward(ad::Tape<T>& tape, int32_t id, const void* ctx) {
  const auto& p = *static_cast<const FourierBasis::Pairs<T>*>(ctx);
  const ad::Node<T>& node = tape.node(id);
  T* dx = tape.node(node.in[0]).grad;
  if (dx == nullptr) return;
  const T* dy = node.grad;
  const int64_t R = node.shape[0], n = node.shape[1];
  const int32_t* idx = p.idx.data();
  const T* coef = p.coef.data();
#pragma omp parallel for schedule(static) if (R * n > 65536)
  for (int64_t b = 0; b < R; ++b) {
    const T* g = dy + b * n;
    T* o = dx + b * n;
    for (int64_t c = 0; c < n; ++c) {
      o[idx[2 * c]] += coef[2 * c] * g[c];
      o[idx[2 * c + 1]] += coef[2 * c + 1] * g[c];
    }
  }
}

// y[b, c] = coef[2c] x[b, idx[2c]] + coef[2c + 1] x[b, idx[2c + 1]], x (R, n).
template <class T>
ad::Var<T> apply_pairs(ad::Var<T> x, const FourierBasis::Pairs<T>& p) {
  ad::Tape<T>& tape = *x.tape;
  ad::Var<T> y = tape.custom({x}, x.shape(), &pairs_backward<T>, &p);
  T* yv = tape.mutable_value(y);
  const T* xv = x.value();
  const int64_t R = x.shape()[0], n = x.shape()[1];
  const int32_t* idx = p.idx.data();
  const T* coef = p.coef.data();
#pragma omp parallel for schedule(static) if (R * n > 65536)
  for (int64_t b = 0; b < R; ++b) {
    const T* in = xv + b * n;
    T* o = yv + b * n;
    for (int64_t c = 0; c < n; ++c)
      o[c] = coef[2 * c] * in[idx[2 * c]] + coef[2 * c + 1] * in[idx[2 * c + 1]];
  }
  return y;
}

// Backward of mix: dx[b, j, :] += sum_h A[h, j] dy[b, h, :].
template <class T>
void mix_backward(ad::Tape<T>& tape, int32_t id, const void* ctx) {
  const auto& mx = *static_cast<const FourierBasis::Mix<T>*>(ctx);
  const ad::Node<T>& node = tape.node(id);
  T* dx = tape.node(node.in[0]).grad;
  if (dx == nullptr) return;
  const T* dy = node.grad;
  const int64_t R = node.shape[0], n = node.shape[1], J = mx.J, m = n / J;
#pragma omp parallel for schedule(static) if (R * n > 65536)
  for (int64_t b = 0; b < R; ++b)
    for (int64_t h = 0; h < J; ++h) {
      const T* g = dy + b * n + h * m;
      for (int64_t j = 0; j < J; ++j) {
        const T a = mx.A[h * J + j];
        if (a == T(0)) continue;
        T* o = dx + b * n + j * m;
        for (int64_t c = 0; c < m; ++c) o[c] += a * g[c];
      }
    }
}

// y[b, h, :] = sum_j A[h, j] x[b, j, :], x (R, J m).
template <class T>
ad::Var<T> apply_mix(ad::Var<T> x, const FourierBasis::Mix<T>& mx) {
  if (!x.valid())
    throw std::invalid_argument("FourierBasis mix: invalid (default-constructed) Var");
  ad::Tape<T>& tape = *x.tape;
  ad::Var<T> y = tape.custom({x}, x.shape(), &mix_backward<T>, &mx);
  T* yv = tape.mutable_value(y);
  const T* xv = x.value();
  const int64_t R = x.shape()[0], n = x.shape()[1], J = mx.J, m = n / J;
#pragma omp parallel for schedule(static) if (R * n > 65536)
  for (int64_t b = 0; b < R; ++b)
    for (int64_t h = 0; h < J; ++h) {
      T* o = yv + b * n + h * m;
      for (int64_t c = 0; c < m; ++c) o[c] = T(0);
      for (int64_t j = 0; j < J; ++j) {
        const T a = mx.A[h * J + j];
        if (a == T(0)) continue;
        const T* in = xv + b * n + j * m;
        for (int64_t c = 0; c < m; ++c) o[c] += a * in[c];
      }
    }
  return y;
}

}  // namespace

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
  ad::Var<T> rows = as_rows(x, dim(), "FourierBasis::to_fourier");
  ad::Var<T> y;
  if (is_regular_multiple()) {
    // true regular layout -> element-major -> per-copy change of basis (A^T).
    y = apply_mix(ad::gather_cols(rows, std::span<const int32_t>(hc_from_true_),
                                  std::span<const int8_t>(ones_)),
                  mix<T>(true));
  } else if (is_pairwise()) {
    y = apply_pairs(rows, pairs<T>(false));
  } else {
    y = ad::matmul(rows, constant_matrix<T>(*x.tape, P_, Pf_));
  }
  return shape.rank == 2 ? y : ad::reshape(y, shape);
}

template <class T>
ad::Var<T> FourierBasis::from_fourier(ad::Var<T> x) const {
  const ad::Shape shape = x.shape();
  ad::Var<T> rows = as_rows(x, dim(), "FourierBasis::from_fourier");
  ad::Var<T> y;
  if (is_regular_multiple()) {
    y = ad::gather_cols(apply_mix(rows, mix<T>(false)), std::span<const int32_t>(true_from_hc_),
                        std::span<const int8_t>(ones_));
  } else if (is_pairwise()) {
    y = apply_pairs(rows, pairs<T>(true));
  } else {
    y = ad::matmul(rows, constant_matrix<T>(*x.tape, P_, Pf_), false, true);
  }
  return shape.rank == 2 ? y : ad::reshape(y, shape);
}

template <class T>
ad::Var<T> FourierBasis::pointwise_in_regular_basis(ad::Var<T> x, ad::Act act) const {
  if (!is_regular_multiple())
    throw std::invalid_argument("FourierBasis::pointwise_in_regular_basis: '" + rep_.name() +
                                "' is not a multiple of the regular representation");
  const ad::Shape shape = x.shape();
  ad::Var<T> rows = as_rows(x, dim(), "FourierBasis::pointwise_in_regular_basis");
  ad::Var<T> y = apply_mix(ad::activation(apply_mix(rows, mix<T>(false)), act), mix<T>(true));
  return shape.rank == 2 ? y : ad::reshape(y, shape);
}

template ad::Var<float> FourierBasis::pointwise_in_regular_basis(ad::Var<float>, ad::Act) const;
template ad::Var<double> FourierBasis::pointwise_in_regular_basis(ad::Var<double>, ad::Act) const;
template ad::Var<float> FourierBasis::to_fourier(ad::Var<float>) const;
template ad::Var<double> FourierBasis::to_fourier(ad::Var<double>) const;
template ad::Var<float> FourierBasis::from_fourier(ad::Var<float>) const;
template ad::Var<double> FourierBasis::from_fourier(ad::Var<double>) const;

}  // namespace symflow::eq
