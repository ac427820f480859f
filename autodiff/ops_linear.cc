// matmul, bmm and the fused linear layer.
#include <algorithm>
#include <string>

#include "autodiff/act_math.h"
#include "autodiff/gemm.h"
#include "autodiff/kernels.h"
#include "autodiff/ops.h"

namespace symflow::ad {

using detail::fail;
using detail::grad_gemm_of;
using detail::grad_of;
using detail::input;

// ---- matmul -------------------------------------------------------------------------------
// Payload: in[0] = a, in[1] = b; trans_a, trans_b, rows = M, cols = K; N from the shape.

namespace {

// The two gradients of C (M, N) = op(A) op(B) for stored A (M, K) or (K, M) and B (K, N) or
// (N, K): dA = beta_a dA + ..., dB = beta_b dB + ... (beta 0 on a gradient's first
// contribution). Shared by matmul and bmm (one batch at a time).
template <class T>
void matmul_backward_one(bool ta, bool tb, int64_t M, int64_t N, int64_t K, const T* A, const T* B,
                         const T* dC, T* dA, T beta_a, T* dB, T beta_b) {
  const int64_t lda = ta ? M : K, ldb = tb ? K : N;
  // Forward: C = op(A) op(B).
  if (dA) {
    if (!ta) {
      // dA (M, K) += dC op(B)^T.
      gemm<T>(false, !tb, M, K, N, T(1), dC, N, B, ldb, beta_a, dA, K);
    } else {
      // dA stored (K, M) += op(B) dC^T.
      gemm<T>(tb, true, K, M, N, T(1), B, ldb, dC, N, beta_a, dA, M);
    }
  }
  if (dB) {
    if (!tb) {
      // dB (K, N) += op(A)^T dC.
      gemm<T>(!ta, false, K, N, M, T(1), A, lda, dC, N, beta_b, dB, N);
    } else {
      // dB stored (N, K) += dC^T op(A).
      gemm<T>(true, ta, N, K, M, T(1), dC, N, A, lda, beta_b, dB, K);
    }
  }
}

}  // namespace

template <class T>
Var<T> matmul(Var<T> a, Var<T> b, bool trans_a, bool trans_b) {
  Tape<T>& t = detail::tape_of(a, "matmul");
  t.check(b, "matmul");
  const Shape& sa = a.shape();
  const Shape& sb = b.shape();
  if (sa.rank != 2 || sb.rank != 2)
    fail("matmul", "expects 2-D operands, got " + sa.str() + " and " + sb.str());
  const int64_t M = trans_a ? sa[1] : sa[0], K = trans_a ? sa[0] : sa[1];
  const int64_t Kb = trans_b ? sb[1] : sb[0], N = trans_b ? sb[0] : sb[1];
  if (K != Kb)
    fail("matmul", "inner dimensions differ: a " + sa.str() + (trans_a ? "^T" : "") + ", b " +
                       sb.str() + (trans_b ? "^T" : ""));
  Var<T> y = t.record(Op::kMatMul, Shape{M, N}, {a, b}, "matmul");
  Node<T>& n = t.node(y.id);
  n.trans_a = trans_a;
  n.trans_b = trans_b;
  n.rows = M;
  n.cols = K;
  gemm<T>(trans_a, trans_b, M, N, K, T(1), a.value(), sa[1], b.value(), sb[1], T(0), n.out, N);
  return y;
}

template <class T>
void detail::bw_matmul(Tape<T>& t, const Node<T>& n) {
  const int64_t M = n.rows, K = n.cols, N = n.shape[1];
  T ba = 1, bb = 1;
  T* dA = grad_gemm_of(t, n, 0, &ba);
  T* dB = grad_gemm_of(t, n, 1, &bb);
  matmul_backward_one<T>(n.trans_a, n.trans_b, M, N, K, input(t, n, 0)->value,
                         input(t, n, 1)->value, n.grad, dA, ba, dB, bb);
}

// ---- bmm ----------------------------------------------------------------------------------------
// Payload: as matmul, per batch; shape (B, M, N).

template <class T>
Var<T> bmm(Var<T> a, Var<T> b, bool trans_a, bool trans_b) {
  Tape<T>& t = detail::tape_of(a, "bmm");
  t.check(b, "bmm");
  const Shape& sa = a.shape();
  const Shape& sb = b.shape();
  if (sa.rank != 3 || sb.rank != 3 || sa[0] != sb[0])
    fail("bmm", "expects 3-D operands with the same batch, got " + sa.str() + " and " + sb.str());
  const int64_t B = sa[0];
  const int64_t M = trans_a ? sa[2] : sa[1], K = trans_a ? sa[1] : sa[2];
  const int64_t Kb = trans_b ? sb[2] : sb[1], N = trans_b ? sb[1] : sb[2];
  if (K != Kb) fail("bmm", "inner dimensions differ: a " + sa.str() + ", b " + sb.str());
  Var<T> y = t.record(Op::kBatchMatMul, Shape{B, M, N}, {a, b}, "bmm");
  Node<T>& n = t.node(y.id);
  n.trans_a = trans_a;
  n.trans_b = trans_b;
  n.rows = M;
  n.cols = K;
  for (int64_t p = 0; p < B; ++p)
    gemm<T>(trans_a, trans_b, M, N, K, T(1), a.value() + p * M * K, sa[2], b.value() + p * K * N,
            sb[2], T(0), n.out + p * M * N, N);
  return y;
}

template <class T>
void detail::bw_bmm(Tape<T>& t, const Node<T>& n) {
  const int64_t B = n.shape[0], M = n.rows, K = n.cols, N = n.shape[2];
  const T* A = input(t, n, 0)->value;
  const T* Bm = input(t, n, 1)->value;
  T ba = 1, bb = 1;
  T* dA = grad_gemm_of(t, n, 0, &ba);
  T* dB = grad_gemm_of(t, n, 1, &bb);
  // Batches write disjoint slices, so the same beta applies to each.
  for (int64_t p = 0; p < B; ++p)
    matmul_backward_one<T>(n.trans_a, n.trans_b, M, N, K, A + p * M * K, Bm + p * K * N,
                           n.grad + p * M * N, dA ? dA + p * M * K : nullptr, ba,
                           dB ? dB + p * K * N : nullptr, bb);
}

// ---- linear ------------------------------------------------------------------------------------
// y = act(x W^T + b). Payload: in = {x, W, b (or -1)}; act; rows = R (rows of x flattened),
// cols = in features; aux = act'(z) (R, out) with z = x W^T + b, kept only when the activation's
// derivative needs z (silu, gelu, gelu_erf, mish) and the node requires grad. The forward has z
// at hand (GELU's tanh of it, SiLU's sigmoid), so it evaluates the derivative with the value
// (act_forward_derivative) and backward needs no activation function; the other activations'
// derivatives are functions of y, evaluated in backward.

template <class T>
Var<T> linear(Var<T> x, Var<T> W, Var<T> b, Act act) {
  Tape<T>& t = detail::tape_of(x, "linear");
  t.check(W, "linear");
  const Shape& sx = x.shape();
  const Shape& sw = W.shape();
  if (sx.rank != 2 && sx.rank != 3)
    fail("linear", "x must be (N, in) or (B, T, in), got " + sx.str());
  if (sw.rank != 2 || sw[1] != sx[sx.rank - 1])
    fail("linear", "W must be (out, in) with in = " + std::to_string(sx[sx.rank - 1]) + ", got " +
                       sw.str() + " for x " + sx.str());
  const int64_t in = sw[1], out = sw[0], R = sx.numel() / std::max<int64_t>(in, 1);
  if (b.valid()) {
    t.check(b, "linear");
    if (b.shape().rank != 1 || b.shape()[0] != out)
      fail("linear", "bias must be (" + std::to_string(out) + "), got " + b.shape().str());
  }
  Shape sy = sx;
  sy.dim[sx.rank - 1] = out;
  Var<T> y = t.record(Op::kLinear, sy, {x, W, b}, "linear");
  const bool keep_d = detail::act_needs_input(act) && t.node(y.id).requires_grad;
  T* d = keep_d ? t.scratch(R * out) : nullptr;
  Node<T>& n = t.node(y.id);
  n.act = act;
  n.rows = R;
  n.cols = in;
  n.aux = d;
  T* yv = n.out;
  const T* bv = b.valid() ? b.value() : nullptr;
  if (act == Act::kNone && !bv) {
    gemm<T>(false, true, R, out, in, T(1), x.value(), in, W.value(), in, T(0), yv, out);
    return y;
  }
  // The epilogue, in place on the block [r0, r1) x [j0, j1) of y: z = y + b, then y = act(z)
  // (and d = act'(z)); run by gemm on the thread that computed the block.
  auto epilogue = [&](int64_t r0, int64_t r1, int64_t j0, int64_t j1, bool may_fork) {
    detail::dispatch_act(act, [&](auto tag) {
      constexpr Act A = decltype(tag)::value;
#pragma omp parallel for schedule(static) if (may_fork && R * out >= detail::kParallelElems)
      for (int64_t r = r0; r < r1; ++r) {
        T* yr = yv + r * out;
        if (d) {
          T* dr = d + r * out;
          if (bv) {
            for (int64_t j = j0; j < j1; ++j)
              yr[j] = detail::act_forward_derivative<A>(yr[j] + bv[j], dr[j]);
          } else {
            for (int64_t j = j0; j < j1; ++j)
              yr[j] = detail::act_forward_derivative<A>(yr[j], dr[j]);
          }
        } else if (bv) {
          for (int64_t j = j0; j < j1; ++j) yr[j] = detail::act_forward<A>(yr[j] + bv[j]);
        } else {
          for (int64_t j = j0; j < j1; ++j) yr[j] = detail::act_forward<A>(yr[j]);
        }
      }
    });
  };
  gemm<T>(false, true, R, out, in, T(1), x.value(), in, W.value(), in, T(0), yv, out,
          GemmEpilogue(epilogue));
  return y;
}

template <class T>
void detail::bw_linear(Tape<T>& t, const Node<T>& n) {
  const int64_t R = n.rows, in = n.cols, out = n.shape[n.shape.rank - 1];
  const T* x = input(t, n, 0)->value;
  const T* W = input(t, n, 1)->value;
  T bx = 1, bw = 1;
  T* dx = grad_gemm_of(t, n, 0, &bx);
  T* dW = grad_gemm_of(t, n, 1, &bw);
  T* db = n.in[2] >= 0 ? grad_of(t, n, 2) : nullptr;
  // Forward: y = act(z), z = x W^T + b. dz = dy * act'(z), act'(z) kept by the forward (aux)
  // or a function of y.
  const T* dz = n.grad;
  if (n.act != Act::kNone) {
    T* g = t.scratch(R * out);
    const T* y = n.value;
    const T* d = n.aux;
    dispatch_act(n.act, [&](auto tag) {
      constexpr Act A = decltype(tag)::value;
#pragma omp parallel for schedule(static) if (R * out >= kParallelElems)
      for (int64_t r = 0; r < R; ++r) {
        const T* dyr = n.grad + r * out;
        T* gr = g + r * out;
        if (d) {
          const T* dr = d + r * out;
          for (int64_t j = 0; j < out; ++j) gr[j] = dyr[j] * dr[j];
        } else {
          const T* yr = y + r * out;
          for (int64_t j = 0; j < out; ++j) gr[j] = dyr[j] * act_derivative<A>(yr[j], yr[j]);
        }
      }
    });
    dz = g;
  }
  if (db) add_column_sums(t, dz, out, R, out, db);  // db (out) += sum_r dz[r, :]
  // dx (R, in) += dz W ; dW (out, in) += dz^T x (beta 0 when this is the first contribution).
  if (dx) gemm<T>(false, false, R, in, out, T(1), dz, out, W, in, bx, dx, in);
  if (dW) gemm<T>(true, false, out, in, R, T(1), dz, out, x, in, bw, dW, in);
}

#define SYMFLOW_INSTANTIATE(T)                                  \
  template Var<T> matmul<T>(Var<T>, Var<T>, bool, bool);        \
  template Var<T> bmm<T>(Var<T>, Var<T>, bool, bool);           \
  template Var<T> linear<T>(Var<T>, Var<T>, Var<T>, Act);       \
  template void detail::bw_matmul<T>(Tape<T>&, const Node<T>&); \
  template void detail::bw_bmm<T>(Tape<T>&, const Node<T>&);    \
  template void detail::bw_linear<T>(Tape<T>&, const Node<T>&);
SYMFLOW_INSTANTIATE(float)
SYMFLOW_INSTANTIATE(double)
#undef SYMFLOW_INSTANTIATE

}  // namespace symflow::ad
