// Row-wise ops over the last axis: softmax, log_softmax, rms_norm, layer_norm.
// Every kernel treats x (..., D) as R = numel / D rows of D; rows are independent, so row loops
// run on OpenMP threads (disjoint outputs, identical results for any thread count). Column sums
// for the scale/bias gradients walk rows in order within disjoint column blocks.
#include <algorithm>
#include <cmath>
#include <string>

#include "autodiff/act_math.h"
#include "autodiff/kernels.h"
#include "autodiff/ops.h"

namespace symflow::ad {

using detail::fail;
using detail::grad_of;
using detail::input;
using detail::kParallelRowElems;

namespace {

template <class T>
void rows_of(const Shape& s, int64_t* R, int64_t* D, const char* who) {
  if (s.rank < 1) fail(who, "x must have rank >= 1, got " + s.str());
  *D = s.dim[s.rank - 1];
  *R = *D ? s.numel() / *D : 0;
}

template <class T>
void check_vec(Var<T> v, int64_t D, const char* who, const char* what, const Shape& xs) {
  detail::tape_of(v, who);
  if (v.shape().rank != 1 || v.shape()[0] != D)
    fail(who, std::string(what) + " must be (" + std::to_string(D) + ") for x " + xs.str() +
                  ", got " + v.shape().str());
}

// acc[j] += sum_r f(r, j) over disjoint column blocks, rows in order.
template <class T, class F>
void column_sums(int64_t R, int64_t D, T* acc, F&& f) {
  constexpr int64_t kCols = 64;
  const int64_t blocks = (D + kCols - 1) / kCols;
#pragma omp parallel for schedule(static) if (R * D >= kParallelRowElems)
  for (int64_t cb = 0; cb < blocks; ++cb) {
    const int64_t j0 = cb * kCols, j1 = std::min(D, j0 + kCols);
    for (int64_t r = 0; r < R; ++r)
      for (int64_t j = j0; j < j1; ++j) acc[j] += f(r, j);
  }
}

}  // namespace

// ---- softmax / log_softmax: in = {x}; rows = R, cols = D ---------------------------------------

template <class T>
static Var<T> softmax_impl(Var<T> x, bool log_form, const char* who) {
  Tape<T>& t = detail::tape_of(x, who);
  int64_t R, D;
  rows_of<T>(x.shape(), &R, &D, who);
  Var<T> y = t.record(log_form ? Op::kLogSoftmax : Op::kSoftmax, x.shape(), {x}, who);
  Node<T>& n = t.node(y.id);
  n.rows = R;
  n.cols = D;
  const T* a = x.value();
  T* o = n.out;
#pragma omp parallel for schedule(static) if (R * D >= kParallelRowElems)
  for (int64_t r = 0; r < R; ++r) {
    const T* ar = a + r * D;
    T* orow = o + r * D;
    T m = ar[0];
#pragma omp simd reduction(max : m)
    for (int64_t j = 1; j < D; ++j) m = std::max(m, ar[j]);
    T s = 0;
#pragma omp simd reduction(+ : s)
    for (int64_t j = 0; j < D; ++j) {
      orow[j] = detail::exp_of(ar[j] - m);
      s += orow[j];
    }
    if (log_form) {
      const T ls = std::log(s);
      for (int64_t j = 0; j < D; ++j) orow[j] = ar[j] - m - ls;
    } else {
      const T inv = T(1) / s;
      for (int64_t j = 0; j < D; ++j) orow[j] *= inv;
    }
  }
  return y;
}

template <class T>
Var<T> softmax(Var<T> x) {
  return softmax_impl(x, false, "softmax");
}
template <class T>
Var<T> log_softmax(Var<T> x) {
  return softmax_impl(x, true, "log_softmax");
}

template <class T>
void detail::bw_softmax(Tape<T>& t, const Node<T>& n) {
  // Forward: y_j = exp(x_j - m) / sum_k exp(x_k - m).
  // dx_j = y_j (dy_j - sum_k dy_k y_k).
  T* dx = grad_of(t, n, 0);
  if (!dx) return;
  const int64_t R = n.rows, D = n.cols;
#pragma omp parallel for schedule(static) if (R * D >= kParallelRowElems)
  for (int64_t r = 0; r < R; ++r) {
    const T* y = n.value + r * D;
    const T* dy = n.grad + r * D;
    T dot = 0;
#pragma omp simd reduction(+ : dot)
    for (int64_t j = 0; j < D; ++j) dot += dy[j] * y[j];
    T* d = dx + r * D;
    for (int64_t j = 0; j < D; ++j) d[j] += y[j] * (dy[j] - dot);
  }
}

template <class T>
void detail::bw_log_softmax(Tape<T>& t, const Node<T>& n) {
  // Forward: y_j = x_j - m - log sum_k exp(x_k - m).
  // dx_j = dy_j - exp(y_j) sum_k dy_k.
  T* dx = grad_of(t, n, 0);
  if (!dx) return;
  const int64_t R = n.rows, D = n.cols;
#pragma omp parallel for schedule(static) if (R * D >= kParallelRowElems)
  for (int64_t r = 0; r < R; ++r) {
    const T* y = n.value + r * D;
    const T* dy = n.grad + r * D;
    T s = 0;
#pragma omp simd reduction(+ : s)
    for (int64_t j = 0; j < D; ++j) s += dy[j];
    T* d = dx + r * D;
    for (int64_t j = 0; j < D; ++j) d[j] += dy[j] - detail::exp_of(y[j]) * s;
  }
}

// ---- rms_norm: in = {x, g}; eps; rows = R, cols = D; aux = rinv (R) ------------------

template <class T>
Var<T> rms_norm(Var<T> x, Var<T> g, double eps) {
  Tape<T>& t = detail::tape_of(x, "rms_norm");
  int64_t R, D;
  rows_of<T>(x.shape(), &R, &D, "rms_norm");
  check_vec(g, D, "rms_norm", "scale g", x.shape());
  if (g.tape != &t) fail("rms_norm", "g from another tape");
  Var<T> y = t.record(Op::kRMSNorm, x.shape(), {x, g}, "rms_norm");
  T* rinv = t.scratch(R);
  Node<T>& n = t.node(y.id);
  n.eps = eps;
  n.rows = R;
  n.cols = D;
  n.aux = rinv;
  const T* a = x.value();
  const T* gv = g.value();
  T* o = n.out;
  const T e = static_cast<T>(eps);
#pragma omp parallel for schedule(static) if (R * D >= kParallelRowElems)
  for (int64_t r = 0; r < R; ++r) {
    const T* ar = a + r * D;
    T ss = 0;
#pragma omp simd reduction(+ : ss)
    for (int64_t j = 0; j < D; ++j) ss += ar[j] * ar[j];
    const T ri = T(1) / std::sqrt(ss / static_cast<T>(D) + e);
    rinv[r] = ri;
    T* orow = o + r * D;
    for (int64_t j = 0; j < D; ++j) orow[j] = ar[j] * ri * gv[j];
  }
  return y;
}

template <class T>
void detail::bw_rms_norm(Tape<T>& t, const Node<T>& n) {
  // Forward: xh_j = x_j r, r = 1 / sqrt(mean_k x_k^2 + eps); y_j = xh_j g_j.
  // dg_j += sum_rows dy_j xh_j;  dxh_j = dy_j g_j;
  // dx_j = r (dxh_j - xh_j mean_k(dxh_k xh_k)).
  const int64_t R = n.rows, D = n.cols;
  const T* x = input(t, n, 0)->value;
  const T* g = input(t, n, 1)->value;
  const T* rinv = n.aux;
  T* dx = grad_of(t, n, 0);
  T* dg = grad_of(t, n, 1);
  if (dg)
    column_sums<T>(
        R, D, dg, [&](int64_t r, int64_t j) { return n.grad[r * D + j] * x[r * D + j] * rinv[r]; });
  if (!dx) return;
  const T invD = T(1) / static_cast<T>(D);
#pragma omp parallel for schedule(static) if (R * D >= kParallelRowElems)
  for (int64_t r = 0; r < R; ++r) {
    const T* xr = x + r * D;
    const T* dy = n.grad + r * D;
    const T ri = rinv[r];
    T dot = 0;  // sum_k dxh_k xh_k
#pragma omp simd reduction(+ : dot)
    for (int64_t j = 0; j < D; ++j) dot += dy[j] * g[j] * xr[j] * ri;
    const T c = dot * invD;
    T* d = dx + r * D;
    for (int64_t j = 0; j < D; ++j) d[j] += ri * (dy[j] * g[j] - xr[j] * ri * c);
  }
}

// ---- layer_norm: in = {x, g, b}; eps; rows = R, cols = D; aux = (mean, rinv) (2R) -------

template <class T>
Var<T> layer_norm(Var<T> x, Var<T> g, Var<T> b, double eps) {
  Tape<T>& t = detail::tape_of(x, "layer_norm");
  int64_t R, D;
  rows_of<T>(x.shape(), &R, &D, "layer_norm");
  check_vec(g, D, "layer_norm", "scale g", x.shape());
  if (b.valid()) check_vec(b, D, "layer_norm", "bias b", x.shape());
  if (g.tape != &t || (b.valid() && b.tape != &t)) fail("layer_norm", "g or b from another tape");
  Var<T> y = t.record(Op::kLayerNorm, x.shape(), {x, g, b}, "layer_norm");
  T* stats = t.scratch(2 * R);
  Node<T>& n = t.node(y.id);
  n.eps = eps;
  n.rows = R;
  n.cols = D;
  n.aux = stats;
  const T* a = x.value();
  const T* gv = g.value();
  const T* bv = b.valid() ? b.value() : nullptr;
  T* o = n.out;
  const T e = static_cast<T>(eps);
  const T invD = T(1) / static_cast<T>(D);
#pragma omp parallel for schedule(static) if (R * D >= kParallelRowElems)
  for (int64_t r = 0; r < R; ++r) {
    const T* ar = a + r * D;
    T mu = 0;
#pragma omp simd reduction(+ : mu)
    for (int64_t j = 0; j < D; ++j) mu += ar[j];
    mu *= invD;
    T var = 0;
#pragma omp simd reduction(+ : var)
    for (int64_t j = 0; j < D; ++j) var += (ar[j] - mu) * (ar[j] - mu);
    var *= invD;
    const T ri = T(1) / std::sqrt(var + e);
    stats[r] = mu;
    stats[R + r] = ri;
    T* orow = o + r * D;
    for (int64_t j = 0; j < D; ++j) orow[j] = (ar[j] - mu) * ri * gv[j] + (bv ? bv[j] : T(0));
  }
  return y;
}

template <class T>
void detail::bw_layer_norm(Tape<T>& t, const Node<T>& n) {
  // Forward: xh_j = (x_j - mu) r, r = 1 / sqrt(var + eps); y_j = xh_j g_j + b_j.
  // db_j += sum_rows dy_j; dg_j += sum_rows dy_j xh_j; dxh_j = dy_j g_j;
  // dx_j = r (dxh_j - mean_k dxh_k - xh_j mean_k(dxh_k xh_k)).
  const int64_t R = n.rows, D = n.cols;
  const T* x = input(t, n, 0)->value;
  const T* g = input(t, n, 1)->value;
  const T* mu = n.aux;
  const T* rinv = n.aux + R;
  T* dx = grad_of(t, n, 0);
  T* dg = grad_of(t, n, 1);
  T* db = n.in[2] >= 0 ? grad_of(t, n, 2) : nullptr;
  if (dg)
    column_sums<T>(R, D, dg, [&](int64_t r, int64_t j) {
      return n.grad[r * D + j] * (x[r * D + j] - mu[r]) * rinv[r];
    });
  if (db) column_sums<T>(R, D, db, [&](int64_t r, int64_t j) { return n.grad[r * D + j]; });
  if (!dx) return;
  const T invD = T(1) / static_cast<T>(D);
#pragma omp parallel for schedule(static) if (R * D >= kParallelRowElems)
  for (int64_t r = 0; r < R; ++r) {
    const T* xr = x + r * D;
    const T* dy = n.grad + r * D;
    const T m = mu[r], ri = rinv[r];
    T s1 = 0, s2 = 0;  // sum_k dxh_k, sum_k dxh_k xh_k
#pragma omp simd reduction(+ : s1, s2)
    for (int64_t j = 0; j < D; ++j) {
      const T dxh = dy[j] * g[j];
      s1 += dxh;
      s2 += dxh * (xr[j] - m) * ri;
    }
    s1 *= invD;
    s2 *= invD;
    T* d = dx + r * D;
    for (int64_t j = 0; j < D; ++j) d[j] += ri * (dy[j] * g[j] - s1 - (xr[j] - m) * ri * s2);
  }
}

#define SYMFLOW_INSTANTIATE(T)                                       \
  template Var<T> softmax<T>(Var<T>);                                \
  template Var<T> log_softmax<T>(Var<T>);                            \
  template Var<T> rms_norm<T>(Var<T>, Var<T>, double);               \
  template Var<T> layer_norm<T>(Var<T>, Var<T>, Var<T>, double);     \
  template void detail::bw_softmax<T>(Tape<T>&, const Node<T>&);     \
  template void detail::bw_log_softmax<T>(Tape<T>&, const Node<T>&); \
  template void detail::bw_rms_norm<T>(Tape<T>&, const Node<T>&);    \
  template void detail::bw_layer_norm<T>(Tape<T>&, const Node<T>&);
SYMFLOW_INSTANTIATE(float)
SYMFLOW_INSTANTIATE(double)
#undef SYMFLOW_INSTANTIATE

}  // namespace symflow::ad
