// c2_linear: the equivariant linear layer of the reflection group C2 in Fourier coordinates, as
// one op (two GEMMs straight into one output, bias and activation in one epilogue pass).
//
// Payload: in = {x, W0, W1, b (or -1)}; act; rows = R (rows of x flattened), cols = n0 (the
// columns of x in the first block); aux = the activation's derivatives (R, 2m), aux[:, c] =
// act'(u), aux[:, m + c] = act'(w) (below), kept when there is an activation and the node
// requires grad: the forward has the pre-activations at hand (GELU's tanh of them, SiLU's
// sigmoid), so backward needs no activation function at all.
//
// Forward: z = [x0 W0^T + b | x1 W1^T] with x0 = x[:, :n0], x1 = x[:, n0:]. Without activation
// y = z. With one (m0 = m1 = m, the Fourier coordinates of regular^m), per copy c with
// t = z[:, c], s = z[:, m + c] (the copy's trivial and sign components):
//   u = (t + s) / sqrt2, w = (t - s) / sqrt2          (its two regular coordinates)
//   y[:, c] = (act(u) + act(w)) / sqrt2, y[:, m + c] = (act(u) - act(w)) / sqrt2.
// Backward (docs/derivations.md): with dy_t = dy[:, c], dy_s = dy[:, m + c],
//   du = act'(u) (dy_t + dy_s) / sqrt2, dw = act'(w) (dy_t - dy_s) / sqrt2,
//   dz[:, c] = (du + dw) / sqrt2, dz[:, m + c] = (du - dw) / sqrt2;
// then db = sum_r dz0, dx0 = dz0 W0, dx1 = dz1 W1, dW0 = dz0^T x0, dW1 = dz1^T x1.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "autodiff/act_math.h"
#include "autodiff/gemm.h"
#include "autodiff/helper_thread.h"
#include "autodiff/kernels.h"
#include "autodiff/ops.h"

namespace symflow::ad {

using detail::fail;
using detail::grad_gemm_of;
using detail::grad_of;
using detail::input;

namespace {

// The two blocks' GEMMs are independent and (for regular features) of the same size, so each
// block runs on a thread of its own: from kSerialGemmWork multiply-adds in an OpenMP region of
// two threads (one single-threaded GEMM each: a GEMM called inside a parallel region runs on
// its caller's thread), below it (batch-1 sampling) through run_in_two, the helper thread
// (helper_thread.h), where an OpenMP region's fork and join would cost as much as the work.
// Either way each block's GEMM is the same call, so the bits do not depend on the path.
constexpr int64_t kBlockHelperMacs = int64_t(1) << 17;  // below: one block after the other

template <class A, class B>
void run_blocks(int64_t macs, A&& block0, B&& block1) {
  if (macs >= kSerialGemmWork && omp_get_max_threads() == 2 && !omp_in_parallel()) {
#pragma omp parallel num_threads(2)
    {
      if (omp_get_thread_num() == 0)
        block0();
      else
        block1();
    }
  } else if (macs >= kBlockHelperMacs) {
    auto parts = [&](int part) { part == 0 ? block0() : block1(); };
    run_in_two(PartsRef(parts));
  } else {
    block0();
    block1();
  }
}

// In place on one row y (2m), holding z: the activation in the regular basis (see the file
// comment); with kKeep also its derivatives at u and w into d (2m).
template <Act A, bool kKeep, class T>
inline void regular_act_row(T* y, T* d, int64_t m) {
  const T h = T(detail::kInvSqrt2);
#pragma omp simd
  for (int64_t c = 0; c < m; ++c) {
    const T t = y[c], s = y[m + c];
    T pu, pw;
    if constexpr (kKeep) {
      pu = detail::act_forward_derivative<A>(h * (t + s), d[c]);
      pw = detail::act_forward_derivative<A>(h * (t - s), d[m + c]);
    } else {
      pu = detail::act_forward<A>(h * (t + s));
      pw = detail::act_forward<A>(h * (t - s));
    }
    y[c] = h * (pu + pw);
    y[m + c] = h * (pu - pw);
  }
}

}  // namespace

template <class T>
Var<T> c2_linear(Var<T> x, Var<T> W0, Var<T> W1, Var<T> b, Act act) {
  const char* who = "c2_linear";
  Tape<T>& t = detail::tape_of(x, who);
  t.check(W0, who);
  t.check(W1, who);
  const Shape& sx = x.shape();
  const Shape& s0 = W0.shape();
  const Shape& s1 = W1.shape();
  if (sx.rank != 2 && sx.rank != 3) fail(who, "x must be (N, in) or (B, T, in), got " + sx.str());
  if (s0.rank != 2 || s1.rank != 2 || s0[0] < 1 || s0[1] < 1 || s1[0] < 1 || s1[1] < 1)
    fail(who,
         "W0 and W1 must be non-empty (out, in) matrices, got " + s0.str() + " and " + s1.str());
  const int64_t n0 = s0[1], n1 = s1[1], m0 = s0[0], m1 = s1[0];
  const int64_t n = n0 + n1, m = m0 + m1;
  if (sx[sx.rank - 1] != n)
    fail(who, "x " + sx.str() + " must have W0's + W1's in features = " + std::to_string(n0) +
                  " + " + std::to_string(n1) + " columns (W0 " + s0.str() + ", W1 " + s1.str() +
                  ")");
  if (act != Act::kNone && m0 != m1)
    fail(who, "an activation needs W0 and W1 with the same out features (regular^m), got " +
                  s0.str() + " and " + s1.str());
  if (b.valid()) {
    t.check(b, who);
    if (b.shape().rank != 1 || b.shape()[0] != m0)
      fail(who,
           "bias must be (" + std::to_string(m0) + ") (W0's out features), got " + b.shape().str());
  }
  const int64_t R = sx.numel() / n;
  Shape sy = sx;
  sy.dim[sx.rank - 1] = m;
  Var<T> y = t.record(Op::kC2Linear, sy, {x, W0, W1, b}, who);
  const bool keep = act != Act::kNone && t.node(y.id).requires_grad;
  T* dact = keep ? t.scratch(R * m) : nullptr;
  Node<T>& nd = t.node(y.id);
  nd.act = act;
  nd.rows = R;
  nd.cols = n0;
  nd.aux = dact;
  T* yv = nd.out;
  T* zv = yv;  // the GEMMs write z there; the epilogue runs in place
  const T* xv = x.value();
  const T* w0 = W0.value();
  const T* w1 = W1.value();
  run_blocks(
      R * (m0 * n0 + m1 * n1),
      [&] { gemm<T>(false, true, R, m0, n0, T(1), xv, n, w0, n0, T(0), zv, m); },
      [&] { gemm<T>(false, true, R, m1, n1, T(1), xv + n0, n, w1, n1, T(0), zv + m0, m); });
  const T* bv = b.valid() ? b.value() : nullptr;
  if (act == Act::kNone && !bv) return y;
  detail::dispatch_act(act, [&](auto tag) {
    constexpr Act A = decltype(tag)::value;
#pragma omp parallel for schedule(static) if (R * m >= detail::kParallelElems)
    for (int64_t r = 0; r < R; ++r) {
      T* zr = zv + r * m;
      if (bv)
        for (int64_t j = 0; j < m0; ++j) zr[j] += bv[j];
      if constexpr (A != Act::kNone) {
        if (dact)
          regular_act_row<A, true>(zr, dact + r * m, m0);
        else
          regular_act_row<A, false>(zr, static_cast<T*>(nullptr), m0);
      }
    }
  });
  return y;
}

template <class T>
void detail::bw_c2_linear(Tape<T>& t, const Node<T>& nd) {
  const Node<T>& nx = *input(t, nd, 0);
  const Node<T>& nw0 = *input(t, nd, 1);
  const Node<T>& nw1 = *input(t, nd, 2);
  const int64_t R = nd.rows, n0 = nd.cols, m0 = nw0.shape[0], m1 = nw1.shape[0];
  const int64_t n1 = nw1.shape[1], n = n0 + n1, m = m0 + m1;
  T bx = 1, bw0 = 1, bw1 = 1;
  T* dx = grad_gemm_of(t, nd, 0, &bx);
  T* dW0 = grad_gemm_of(t, nd, 1, &bw0);
  T* dW1 = grad_gemm_of(t, nd, 2, &bw1);
  T* db = nd.in[3] >= 0 ? grad_of(t, nd, 3) : nullptr;
  const T* dz = nd.grad;
  if (nd.act != Act::kNone) {
    T* g = t.scratch(R * m);
    const T* dact = nd.aux;
    const T h = T(detail::kInvSqrt2);
#pragma omp parallel for schedule(static) if (R * m >= kParallelElems)
    for (int64_t r = 0; r < R; ++r) {
      const T* dr = dact + r * m;
      const T* dyr = nd.grad + r * m;
      T* gr = g + r * m;
#pragma omp simd
      for (int64_t c = 0; c < m0; ++c) {
        const T du = dr[c] * h * (dyr[c] + dyr[m0 + c]);
        const T dw = dr[m0 + c] * h * (dyr[c] - dyr[m0 + c]);
        gr[c] = h * (du + dw);
        gr[m0 + c] = h * (du - dw);
      }
    }
    dz = g;
  }
  if (db) add_column_sums(t, dz, m, R, m0, db);  // db (m0) += sum_r dz[r, :m0]
  const T* x = nx.value;
  // The two blocks of dx are disjoint columns, so both take the same beta.
  run_blocks(
      R * (m0 * n0 + m1 * n1) * ((dx ? 1 : 0) + (dW0 || dW1 ? 1 : 0)),
      [&] {
        if (dx) gemm<T>(false, false, R, n0, m0, T(1), dz, m, nw0.value, n0, bx, dx, n);
        if (dW0) gemm<T>(true, false, m0, n0, R, T(1), dz, m, x, n, bw0, dW0, n0);
      },
      [&] {
        if (dx) gemm<T>(false, false, R, n1, m1, T(1), dz + m0, m, nw1.value, n1, bx, dx + n0, n);
        if (dW1) gemm<T>(true, false, m1, n1, R, T(1), dz + m0, m, x + n0, n, bw1, dW1, n1);
      });
}

#define SYMFLOW_INSTANTIATE(T)                                       \
  template Var<T> c2_linear<T>(Var<T>, Var<T>, Var<T>, Var<T>, Act); \
  template void detail::bw_c2_linear<T>(Tape<T>&, const Node<T>&);
SYMFLOW_INSTANTIATE(float)
SYMFLOW_INSTANTIATE(double)
#undef SYMFLOW_INSTANTIATE

}  // namespace symflow::ad
