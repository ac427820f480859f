// Fused multi-head scaled dot-product attention.
//
// Payload: in = {q, k, v, additive mask or -1}; i[0] = H, i[1] = Dk, i[2] = mask batched (0/1),
// i[3] = mask kind (0 none, 1 additive, 2 boolean); s[0] = 1/sqrt(Dk); list = boolean mask
// (as int32); aux = probabilities P (B, H, Tq, Tk).
// Work is split over the B*H (batch, head) pairs: each writes only its own columns of the
// output and of dq, dk, dv, so threads never share an output and results do not depend on the
// thread count.
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "autodiff/act_math.h"
#include "autodiff/kernels.h"
#include "autodiff/ops.h"

namespace symflow::ad {

using detail::fail;
using detail::grad_of;
using detail::input;

namespace {

constexpr int64_t kParallelAttnWork = 1 << 14;  // Tq*Tk*(Dk+Dv)*B*H multiply-adds

template <class T>
Var<T> attention_impl(Var<T> q, Var<T> k, Var<T> v, int heads, Var<T> amask,
                      std::span<const uint8_t> keep, Shape keep_shape, int kind) {
  const char* who = "attention";
  Tape<T>& t = *q.tape;
  t.check(q, who);
  t.check(k, who);
  t.check(v, who);
  if (k.tape != &t || v.tape != &t) fail(who, "q, k, v from different tapes");
  const Shape &sq = q.shape(), &sk = k.shape(), &sv = v.shape();
  if (sq.rank != 3 || sk.rank != 3 || sv.rank != 3)
    fail(who, "q, k, v must be (B, T, H*D), got " + sq.str() + ", " + sk.str() + ", " + sv.str());
  const int64_t B = sq[0], Tq = sq[1], Tk = sk[1];
  if (heads <= 0 || sq[2] % heads || sv[2] % heads)
    fail(who, "heads = " + std::to_string(heads) + " must divide the last axis of q " + sq.str() +
                  " and v " + sv.str());
  if (sk[0] != B || sv[0] != B || sv[1] != Tk || sk[2] != sq[2])
    fail(who, "incompatible q " + sq.str() + ", k " + sk.str() + ", v " + sv.str() +
                  " (need k (B, Tk, H*Dk), v (B, Tk, H*Dv))");
  const int64_t H = heads, Dk = sq[2] / H, Dv = sv[2] / H;
  int batched = 0;
  const Shape ms = kind == 1 ? amask.shape() : keep_shape;
  if (kind != 0) {
    const bool two = ms.rank == 2 && ms[0] == Tq && ms[1] == Tk;
    const bool three = ms.rank == 3 && ms[0] == B && ms[1] == Tq && ms[2] == Tk;
    if (!two && !three)
      fail(who, "mask must be (Tq, Tk) = (" + std::to_string(Tq) + ", " + std::to_string(Tk) +
                    ") or (B, Tq, Tk), got " + ms.str());
    batched = three;
  }
  if (kind == 1) {
    t.check(amask, who);
    if (amask.tape != &t) fail(who, "mask from another tape");
    if (t.requires_grad(amask)) fail(who, "the additive mask must not require grad");
  }
  int64_t list = -1;
  if (kind == 2) {
    if (static_cast<int64_t>(keep.size()) != ms.numel())
      fail(who,
           "boolean mask has " + std::to_string(keep.size()) + " values for shape " + ms.str());
    for (std::size_t e = 0; e < keep.size(); ++e) {
      const int32_t kv = keep[e] ? 1 : 0;
      const int64_t off = t.push_list(&kv, 1);
      if (e == 0) list = off;
    }
  }
  Var<T> y =
      t.record(Op::kAttention, Shape{B, Tq, H * Dv}, {q, k, v, kind == 1 ? amask : Var<T>{}}, who);
  T* P = t.scratch(B * H * Tq * Tk);
  Node<T>& n = t.node(y.id);
  n.i[0] = H;
  n.i[1] = Dk;
  n.i[2] = batched;
  n.i[3] = kind;
  n.s[0] = 1.0 / std::sqrt(static_cast<double>(Dk));
  n.aux = P;
  n.list = list;
  n.list_len = kind == 2 ? ms.numel() : 0;
  const T* Q = q.value();
  const T* K = k.value();
  const T* V = v.value();
  const T* M = kind == 1 ? amask.value() : nullptr;
  const int32_t* keepv = kind == 2 ? t.list(list) : nullptr;
  T* O = n.value;
  const T sc = static_cast<T>(n.s[0]);
  const int64_t ldq = H * Dk, ldv = H * Dv;
  const int64_t work = B * H * Tq * Tk * (Dk + Dv);
#pragma omp parallel for schedule(static) if (work >= kParallelAttnWork)
  for (int64_t bh = 0; bh < B * H; ++bh) {
    const int64_t b = bh / H, h = bh % H;
    const int64_t moff = batched ? b * Tq * Tk : 0;
    for (int64_t i = 0; i < Tq; ++i) {
      const T* qi = Q + (b * Tq + i) * ldq + h * Dk;
      T* p = P + (bh * Tq + i) * Tk;
      // Forward: S_ij = sc q_i . k_j + mask_ij; P_i = softmax(S_i).
      T mx = -std::numeric_limits<T>::infinity();
      for (int64_t j = 0; j < Tk; ++j) {
        if (keepv && !keepv[moff + i * Tk + j]) {
          p[j] = -std::numeric_limits<T>::infinity();
          continue;
        }
        const T* kj = K + (b * Tk + j) * ldq + h * Dk;
        T s = 0;
#pragma omp simd reduction(+ : s)
        for (int64_t d = 0; d < Dk; ++d) s += qi[d] * kj[d];
        s *= sc;
        if (M) s += M[moff + i * Tk + j];
        p[j] = s;
        mx = std::max(mx, s);
      }
      T* oi = O + (b * Tq + i) * ldv + h * Dv;
      for (int64_t e = 0; e < Dv; ++e) oi[e] = T(0);
      if (mx == -std::numeric_limits<T>::infinity()) {  // nothing to attend to
        for (int64_t j = 0; j < Tk; ++j) p[j] = T(0);
        continue;
      }
      T sum = 0;
#pragma omp simd reduction(+ : sum)
      for (int64_t j = 0; j < Tk; ++j) {
        p[j] = keepv && !keepv[moff + i * Tk + j] ? T(0) : detail::exp_of(p[j] - mx);
        sum += p[j];
      }
      const T inv = T(1) / sum;
      // O_i = sum_j P_ij v_j.
      for (int64_t j = 0; j < Tk; ++j) {
        p[j] *= inv;
        const T pj = p[j];
        const T* vj = V + (b * Tk + j) * ldv + h * Dv;
        for (int64_t e = 0; e < Dv; ++e) oi[e] += pj * vj[e];
      }
    }
  }
  return y;
}

}  // namespace

template <class T>
Var<T> attention(Var<T> q, Var<T> k, Var<T> v, int heads) {
  return attention_impl<T>(q, k, v, heads, Var<T>{}, {}, Shape{}, 0);
}
template <class T>
Var<T> attention(Var<T> q, Var<T> k, Var<T> v, int heads, Var<T> additive_mask) {
  if (!additive_mask.valid()) return attention(q, k, v, heads);
  return attention_impl<T>(q, k, v, heads, additive_mask, {}, Shape{}, 1);
}
template <class T>
Var<T> attention(Var<T> q, Var<T> k, Var<T> v, int heads, std::span<const uint8_t> keep,
                 Shape keep_shape) {
  return attention_impl<T>(q, k, v, heads, Var<T>{}, keep, keep_shape, 2);
}

template <class T>
void detail::bw_attention(Tape<T>& t, const Node<T>& n) {
  // Forward (per batch b, head h): S = sc Q K^T (+ mask), P = softmax_rows(S), O = P V.
  // dV = P^T dO; dP = dO V^T; dS_ij = P_ij (dP_ij - sum_l P_il dP_il);
  // dQ = sc dS K; dK = sc dS^T Q.
  const Node<T>& nq = *input(t, n, 0);
  const Node<T>& nk = *input(t, n, 1);
  const Node<T>& nv = *input(t, n, 2);
  T* dQ = grad_of(t, n, 0);
  T* dK = grad_of(t, n, 1);
  T* dV = grad_of(t, n, 2);
  const int64_t B = nq.shape[0], Tq = nq.shape[1], Tk = nk.shape[1];
  const int64_t H = n.i[0], Dk = n.i[1], Dv = nv.shape[2] / H;
  const int64_t ldq = H * Dk, ldv = H * Dv;
  const T* Q = nq.value;
  const T* K = nk.value;
  const T* V = nv.value;
  const T* P = n.aux;
  const T* dO = n.grad;
  const T sc = static_cast<T>(n.s[0]);
  T* dSbuf = t.scratch(B * H * Tk);  // one row of dS per (b, h)
  const int64_t work = B * H * Tq * Tk * (Dk + Dv);
#pragma omp parallel for schedule(static) if (work >= kParallelAttnWork)
  for (int64_t bh = 0; bh < B * H; ++bh) {
    const int64_t b = bh / H, h = bh % H;
    T* ds = dSbuf + bh * Tk;
    for (int64_t i = 0; i < Tq; ++i) {
      const T* p = P + (bh * Tq + i) * Tk;
      const T* doi = dO + (b * Tq + i) * ldv + h * Dv;
      // dP_ij = dO_i . v_j ; dV_j += P_ij dO_i.
      T dot = 0;
      for (int64_t j = 0; j < Tk; ++j) {
        const T* vj = V + (b * Tk + j) * ldv + h * Dv;
        T s = 0;
#pragma omp simd reduction(+ : s)
        for (int64_t e = 0; e < Dv; ++e) s += doi[e] * vj[e];
        ds[j] = s;
        dot += p[j] * s;
        if (dV) {
          T* dvj = dV + (b * Tk + j) * ldv + h * Dv;
          const T pj = p[j];
          for (int64_t e = 0; e < Dv; ++e) dvj[e] += pj * doi[e];
        }
      }
      // dS_ij = P_ij (dP_ij - sum_l P_il dP_il), times sc for the q.k products.
      for (int64_t j = 0; j < Tk; ++j) ds[j] = sc * p[j] * (ds[j] - dot);
      const T* qi = Q + (b * Tq + i) * ldq + h * Dk;
      T* dqi = dQ ? dQ + (b * Tq + i) * ldq + h * Dk : nullptr;
      for (int64_t j = 0; j < Tk; ++j) {
        const T g = ds[j];
        if (g == T(0)) continue;
        const T* kj = K + (b * Tk + j) * ldq + h * Dk;
        if (dqi)
          for (int64_t d = 0; d < Dk; ++d) dqi[d] += g * kj[d];
        if (dK) {
          T* dkj = dK + (b * Tk + j) * ldq + h * Dk;
          for (int64_t d = 0; d < Dk; ++d) dkj[d] += g * qi[d];
        }
      }
    }
  }
}

#define SYMFLOW_INSTANTIATE(T)                                                                \
  template Var<T> attention<T>(Var<T>, Var<T>, Var<T>, int);                                  \
  template Var<T> attention<T>(Var<T>, Var<T>, Var<T>, int, Var<T>);                          \
  template Var<T> attention<T>(Var<T>, Var<T>, Var<T>, int, std::span<const uint8_t>, Shape); \
  template void detail::bw_attention<T>(Tape<T>&, const Node<T>&);
SYMFLOW_INSTANTIATE(float)
SYMFLOW_INSTANTIATE(double)
#undef SYMFLOW_INSTANTIATE

}  // namespace symflow::ad
