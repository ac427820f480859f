// The ops of the tape: free functions on Var<T>, each with a forward (run immediately, when the
// op is recorded) and a backward kernel (run by Tape::backward through one switch).
//
// Conventions:
//  - Row-major everywhere; "the last axis" is the fastest-varying one.
//  - No implicit broadcasting: same-shape ops throw on a shape mismatch, and every broadcast is
//    named (add_row, mul_row, add_col, mul_col, repeat, add_scalar, scale).
//  - Every error is a std::invalid_argument whose message names the op and the shapes.
//  - All inputs must come from the same tape; the result lives on that tape.
//  - T is float (training) or double (gradient checks).
#pragma once

#include <cstdint>
#include <initializer_list>
#include <span>
#include <vector>

#include "autodiff/tape.h"

namespace symflow::ad {

// ---- Matrix products --------------------------------------------------------------------
// a (M, K) or, with trans_a, (K, M); b (K, N) or, with trans_b, (N, K) -> (M, N).
template <class T>
Var<T> matmul(Var<T> a, Var<T> b, bool trans_a = false, bool trans_b = false);
// Batched: a (B, M, K) [or (B, K, M) with trans_a], b (B, K, N) [or (B, N, K)] -> (B, M, N).
template <class T>
Var<T> bmm(Var<T> a, Var<T> b, bool trans_a = false, bool trans_b = false);
// y = act(x W^T + b) over the last axis of x. x (N, in) or (B, T, in); W (out, in) (PyTorch
// layout); b (out) or an invalid Var{} for no bias. Result (N, out) or (B, T, out).
template <class T>
Var<T> linear(Var<T> x, Var<T> W, Var<T> b, Act act = Act::kNone);
// The equivariant linear layer of C2 in Fourier coordinates (eq::ELinear's fast path), one op:
// x (N, n0 + n1) or (B, T, n0 + n1), W0 (m0, n0), W1 (m1, n1), b (m0) or Var{} ->
// z = [x[:, :n0] W0^T + b | x[:, n0:] W1^T], (N, m0 + m1) or (B, T, m0 + m1): the invariant
// block with its bias, the sign block without. With act != kNone (needs m0 == m1 = m, i.e. the
// output is regular^m) the activation is applied in the regular basis: per copy c, with
// t = z[:, c], s = z[:, m + c], u = (t + s)/sqrt2, w = (t - s)/sqrt2,
// y[:, c] = (act(u) + act(w))/sqrt2, y[:, m + c] = (act(u) - act(w))/sqrt2 (eq::EPointwise).
template <class T>
Var<T> c2_linear(Var<T> x, Var<T> W0, Var<T> W1, Var<T> b, Act act = Act::kNone);

// ---- Elementwise, same shape --------------------------------------------------------------
template <class T>
Var<T> add(Var<T> a, Var<T> b);
template <class T>
Var<T> sub(Var<T> a, Var<T> b);
template <class T>
Var<T> mul(Var<T> a, Var<T> b);
template <class T>
Var<T> div(Var<T> a, Var<T> b);

// ---- Explicit broadcasts --------------------------------------------------------------------
// a (..., D), b (D): y[..., j] = a[..., j] + b[j] (resp. *).
template <class T>
Var<T> add_row(Var<T> a, Var<T> b);
template <class T>
Var<T> mul_row(Var<T> a, Var<T> b);
// a (..., D) seen as (R, D) with R = numel / D, b with R elements (e.g. (N) for a (N, D), or
// (B, T) for a (B, T, D)): y[r, j] = a[r, j] + b[r] (resp. *).
template <class T>
Var<T> add_col(Var<T> a, Var<T> b);
template <class T>
Var<T> mul_col(Var<T> a, Var<T> b);
// Inserts a new axis of size n at position axis (0..rank) and copies x along it:
// x (B, D), repeat(x, 1, T) -> (B, T, D). Backward sums over the new axis.
template <class T>
Var<T> repeat(Var<T> x, int axis, int64_t n);

// ---- Scalars and unary ------------------------------------------------------------------------
template <class T>
Var<T> scale(Var<T> x, double c);  // c x
template <class T>
Var<T> add_scalar(Var<T> x, double c);  // x + c
template <class T>
Var<T> exp(Var<T> x);
template <class T>
Var<T> log(Var<T> x);  // natural log; x > 0
template <class T>
Var<T> sqrt(Var<T> x);  // x >= 0 (gradient infinite at 0)
template <class T>
Var<T> square(Var<T> x);
template <class T>
Var<T> activation(Var<T> x, Act act);  // act applied elementwise
template <class T>
Var<T> tanh(Var<T> x);
template <class T>
Var<T> sigmoid(Var<T> x);
template <class T>
Var<T> relu(Var<T> x);
template <class T>
Var<T> silu(Var<T> x);
template <class T>
Var<T> gelu(Var<T> x);  // tanh approximation (Act::kGELU)
template <class T>
Var<T> gelu_erf(Var<T> x);  // exact erf form (Act::kGELUErf)
template <class T>
Var<T> mish(Var<T> x);

// ---- Reductions ---------------------------------------------------------------------------------
// Over all elements -> scalar (shape (), numel 1). Float sums accumulate in double, in a fixed
// order (independent of the thread count).
template <class T>
Var<T> sum(Var<T> x);
template <class T>
Var<T> mean(Var<T> x);
// Along one axis, which is removed: x (A, B, C), sum(x, 1) -> (A, C).
template <class T>
Var<T> sum(Var<T> x, int axis);
template <class T>
Var<T> mean(Var<T> x, int axis);

// ---- Shape
// --------------------------------------------------------------------------------------- Same
// numel, new shape; no copy (the result aliases x's value and gradient).
template <class T>
Var<T> reshape(Var<T> x, Shape shape);
// A copy of x's value that no gradient flows through (PyTorch's x.detach(), copied into the
// arena): backward stops here, x's own graph is left as it is. For losses that treat a
// prediction as a fixed target, e.g. equivreg's consistency term with a stop-gradient.
template <class T>
Var<T> detach(Var<T> x);
// 2-D transpose (M, N) -> (N, M).
template <class T>
Var<T> transpose(Var<T> x);
// Swaps axes a0 and a1 of a 2-D, 3-D or 4-D tensor (copies).
template <class T>
Var<T> transpose(Var<T> x, int a0, int a1);
// Concatenates along axis; all other dims must match. Any number of inputs >= 1.
template <class T>
Var<T> concat(std::span<const Var<T>> xs, int axis);
template <class T>
Var<T> concat(std::initializer_list<Var<T>> xs, int axis);
// Elements [start, start + len) along axis.
template <class T>
Var<T> slice(Var<T> x, int axis, int64_t start, int64_t len);
// Rows of x (axis 0) by index: x (N, ...) -> (M, ...), y[m] = x[index[m]]; indices may repeat
// (backward scatter-adds).
template <class T>
Var<T> index_select(Var<T> x, std::span<const int32_t> index);
// Signed gather over the last axis: x (..., D) -> (..., M), y[..., i] = sign[i] x[..., perm[i]].
// perm and sign have M entries (M may differ from D); sign entries are +1 or -1. With
// eq::SignedPerm p: gather_cols(x, p.perm, p.sign) applies the representation to each row.
template <class T>
Var<T> gather_cols(Var<T> x, std::span<const int32_t> perm, std::span<const int8_t> sign);

// ---- Normalisation and attention ------------------------------------------------------------
// Over the last axis, max-subtracted. A row whose entries are all -inf has no softmax (0 / 0)
// and gives NaN under every compiler (GCC's OpenMP max reduction finds -inf and -inf - -inf is
// NaN; Clang's starts its lanes at lowest() and the sum of exp is 0); masked rows belong to
// attention, whose kernels give a row with nothing to attend to zeros instead.
template <class T>
Var<T> softmax(Var<T> x);
template <class T>
Var<T> log_softmax(Var<T> x);
// y = x / sqrt(mean(x^2) + eps) * g over the last axis; g (D).
template <class T>
Var<T> rms_norm(Var<T> x, Var<T> g, double eps = 1e-6);
// y = (x - mean) / sqrt(var + eps) * g + b over the last axis (biased variance); g, b (D);
// b may be an invalid Var{} for no bias.
template <class T>
Var<T> layer_norm(Var<T> x, Var<T> g, Var<T> b, double eps = 1e-5);
// Multi-head scaled dot-product attention, fused forward and backward.
// q (B, Tq, H*Dk), k (B, Tk, H*Dk), v (B, Tk, H*Dv) -> (B, Tq, H*Dv); head h uses columns
// [h*Dk, (h+1)*Dk). Scores are q.k / sqrt(Dk). The probabilities (B, H, Tq, Tk) are kept for
// backward.
template <class T>
Var<T> attention(Var<T> q, Var<T> k, Var<T> v, int heads);
// With an additive mask (Tq, Tk) or (B, Tq, Tk) added to the scores of every head (use a large
// negative number, not -inf, to mask). The mask is treated as a constant: it must not require
// grad.
template <class T>
Var<T> attention(Var<T> q, Var<T> k, Var<T> v, int heads, Var<T> additive_mask);
// With a boolean mask, keep (Tq, Tk) or (B, Tq, Tk) values: nonzero = may attend. A query row
// with nothing to attend to outputs zeros (and gets zero gradient).
template <class T>
Var<T> attention(Var<T> q, Var<T> k, Var<T> v, int heads, std::span<const uint8_t> keep,
                 Shape keep_shape);
// Self-attention on the Fourier coordinates of regular features of C2 (eq::EMultiHeadAttention),
// q, k, v packed as one c2_linear with stacked weights writes them: qkv (B, T, 6m) =
// [q0 | k0 | v0 | q1 | k1 | v1] (each m columns; block 0 holds the trivial irrep's m copies,
// block 1 the sign irrep's) -> (B, T, 2m) = [o0 | o1]. Head h (H divides m, p = m / H) holds
// copies [h p, (h + 1) p) of both blocks: q_h = (q0[:, h p + i], q1[:, h p + i]) for i < p,
// and likewise k_h, v_h, o_h; scores q_h . k_h / sqrt(2p). Equal to gathering every head's
// columns, attention(q, k, v, H) and scattering the result back, without the copies.
template <class T>
Var<T> c2_attention(Var<T> qkv, int heads);

// ---- Losses
// -------------------------------------------------------------------------------------- mean((a -
// b)^2) over all elements -> scalar.
template <class T>
Var<T> mse(Var<T> a, Var<T> b);
// sum(w (a - b)^2) / numel -> scalar; w has a's shape (gradient flows to w too).
template <class T>
Var<T> weighted_mse(Var<T> a, Var<T> b, Var<T> w);

// ---- Operators (same-shape elementwise; scalars broadcast explicitly) -----------------------
template <class T>
Var<T> operator+(Var<T> a, Var<T> b) {
  return add(a, b);
}
template <class T>
Var<T> operator-(Var<T> a, Var<T> b) {
  return sub(a, b);
}
template <class T>
Var<T> operator*(Var<T> a, Var<T> b) {
  return mul(a, b);
}
template <class T>
Var<T> operator/(Var<T> a, Var<T> b) {
  return div(a, b);
}
template <class T>
Var<T> operator-(Var<T> a) {
  return scale(a, -1.0);
}
template <class T>
Var<T> operator*(double c, Var<T> a) {
  return scale(a, c);
}
template <class T>
Var<T> operator*(Var<T> a, double c) {
  return scale(a, c);
}

}  // namespace symflow::ad
