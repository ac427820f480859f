// Fused multi-head scaled dot-product attention.
//
// Payload: in = {q, k, v, additive mask or -1}; heads = H, head_dim = Dk, mask_batched,
// mask_kind (0 none, 1 additive, 2 boolean); scalar = 1/sqrt(Dk); list = boolean mask
// (as int32); aux = probabilities P (B, H, Tq, Tk).
// Work is split over the B*H (batch, head) pairs: each writes only its own columns of the
// output and of dq, dk, dv, so threads never share an output and results do not depend on the
// thread count.
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <type_traits>

#include "autodiff/act_math.h"
#include "autodiff/kernels.h"
#include "autodiff/ops.h"

namespace symflow::ad {

using detail::fail;
using detail::grad_of;
using detail::input;

namespace {

constexpr int64_t kParallelAttnWork = 1 << 14;  // Tq*Tk*(Dk+Dv)*B*H multiply-adds

// Calls f(integral_constant<int, Dk>, integral_constant<int, Dv>) for the common head sizes
// (compile-time sizes let the compiler keep a row of the output in registers), else with 0s.
template <class F>
void dispatch_head_dims(int64_t Dk, int64_t Dv, F&& f) {
  using std::integral_constant;
  if (Dk == Dv && Dk == 16) return f(integral_constant<int, 16>{}, integral_constant<int, 16>{});
  if (Dk == Dv && Dk == 32) return f(integral_constant<int, 32>{}, integral_constant<int, 32>{});
  if (Dk == Dv && Dk == 64) return f(integral_constant<int, 64>{}, integral_constant<int, 64>{});
  f(integral_constant<int, 0>{}, integral_constant<int, 0>{});
}

// A row of scores p (Tk, -inf where masked out) with maximum mx -> its softmax, in place;
// false, with p all 0, when every score is -inf (nothing to attend to).
template <class T>
inline bool softmax_row(T* p, int64_t Tk, T mx) {
  if (mx == -std::numeric_limits<T>::infinity()) {
    for (int64_t j = 0; j < Tk; ++j) p[j] = T(0);
    return false;
  }
  T sum = 0;
#pragma omp simd reduction(+ : sum)
  for (int64_t j = 0; j < Tk; ++j) {
    p[j] = detail::exp_of(p[j] - mx);  // masked-out scores are -inf: exactly 0
    sum += p[j];
  }
  const T inv = T(1) / sum;
  for (int64_t j = 0; j < Tk; ++j) p[j] *= inv;
  return true;
}

// One (batch, head): q (Tq rows, stride ldq), k (Tk, ldq), v (Tk, ldv), o (Tq, ldv) already
// offset to this head's columns; p (Tq, Tk) the probabilities; mask/keep (Tq, Tk) or null.
// DK/DV > 0 fix the head sizes at compile time (0: use dk/dv).
template <class T, int DK, int DV>
void attention_forward_bh(const T* q, const T* k, const T* v, T* o, T* P, const T* mask,
                          const int32_t* keep, int64_t Tq, int64_t Tk, int64_t dk, int64_t dv,
                          int64_t ldq, int64_t ldv, T sc) {
  const int64_t Dk = DK ? DK : dk, Dv = DV ? DV : dv;
  for (int64_t i = 0; i < Tq; ++i) {
    const T* qi = q + i * ldq;
    T* p = P + i * Tk;
    // Forward: S_ij = sc q_i . k_j + mask_ij; P_i = softmax(S_i).
    T mx = -std::numeric_limits<T>::infinity();
    for (int64_t j = 0; j < Tk; ++j) {
      if (keep && !keep[i * Tk + j]) {
        p[j] = -std::numeric_limits<T>::infinity();
        continue;
      }
      const T* kj = k + j * ldq;
      T s = 0;
#pragma omp simd reduction(+ : s)
      for (int64_t d = 0; d < Dk; ++d) s += qi[d] * kj[d];
      s *= sc;
      if (mask) s += mask[i * Tk + j];
      p[j] = s;
      mx = std::max(mx, s);
    }
    T* oi = o + i * ldv;
    if (!softmax_row(p, Tk, mx)) {  // nothing to attend to
      for (int64_t e = 0; e < Dv; ++e) oi[e] = T(0);
      continue;
    }
    // O_i = sum_j P_ij v_j, accumulated in registers when DV is fixed.
    if constexpr (DV > 0) {
      T acc[DV] = {};
      for (int64_t j = 0; j < Tk; ++j) {
        const T pj = p[j];
        const T* vj = v + j * ldv;
        for (int e = 0; e < DV; ++e) acc[e] += pj * vj[e];
      }
      for (int e = 0; e < DV; ++e) oi[e] = acc[e];
    } else {
      for (int64_t e = 0; e < Dv; ++e) oi[e] = T(0);
      for (int64_t j = 0; j < Tk; ++j) {
        const T pj = p[j];
        const T* vj = v + j * ldv;
        for (int64_t e = 0; e < Dv; ++e) oi[e] += pj * vj[e];
      }
    }
  }
}

// Keys (forward) and values (backward) of one (batch, head) are copied transposed onto the stack,
// (D, Tk rounded up to 16), when the head size is fixed and Tk is at most this: a row of scores
// is then D vector multiply-adds over the keys instead of Tk dot products, each ending in a
// horizontal sum (with head size 16 one dot product is a single vector, and the sums cost more
// than the multiply-adds).
constexpr int64_t kMaxTransposedKeys = 64;

inline int64_t round_up16(int64_t n) { return (n + 15) & ~int64_t(15); }

// a (rows, ld) -> at (D, ldt): at[d * ldt + j] = a[j * ld + d] for j < rows, zero for
// rows <= j < ldt.
template <class T, int D>
void transpose_rows(const T* a, int64_t rows, int64_t ld, T* at, int64_t ldt) {
  for (int d = 0; d < D; ++d) {
    T* row = at + d * ldt;
    for (int64_t j = 0; j < rows; ++j) row[j] = a[j * ld + d];
    for (int64_t j = rows; j < ldt; ++j) row[j] = T(0);
  }
}

// s[j] = sum_d x[d] at[d * ldt + j] for j < ldt (vectorised over j).
template <class T, int D>
inline void row_times_transposed(const T* x, const T* at, int64_t ldt, T* s) {
  for (int64_t j = 0; j < ldt; ++j) s[j] = T(0);
  for (int d = 0; d < D; ++d) {
    const T xd = x[d];
    const T* row = at + d * ldt;
#pragma omp simd
    for (int64_t j = 0; j < ldt; ++j) s[j] += xd * row[j];
  }
}

// attention_forward_bh for fixed head sizes and Tk <= kMaxTransposedKeys: the same results up to
// the order of each dot product's additions.
template <class T, int DK, int DV>
void attention_forward_bh_transposed(const T* q, const T* k, const T* v, T* o, T* P,
                                     const T* mask, const int32_t* keep, int64_t Tq, int64_t Tk,
                                     int64_t ldq, int64_t ldv, T sc) {
  const int64_t ldt = round_up16(Tk);
  alignas(64) T kt[DK * kMaxTransposedKeys];
  alignas(64) T s[kMaxTransposedKeys];
  transpose_rows<T, DK>(k, Tk, ldq, kt, ldt);
  constexpr T kNegInf = -std::numeric_limits<T>::infinity();
  for (int64_t i = 0; i < Tq; ++i) {
    T* p = P + i * Tk;
    row_times_transposed<T, DK>(q + i * ldq, kt, ldt, s);
    // S_ij = sc q_i . k_j + mask_ij; P_i = softmax(S_i).
    // The masks are tested outside the loops: a vectorised `keep && !keep[j]` became a masked
    // load from keep's address even when keep is null, and a masked load from an invalid
    // address with an all-false mask takes a microcode assist (half the kernel's time).
    if (mask) {
      for (int64_t j = 0; j < Tk; ++j) p[j] = s[j] * sc + mask[i * Tk + j];
    } else {
      for (int64_t j = 0; j < Tk; ++j) p[j] = s[j] * sc;
    }
    if (keep)
      for (int64_t j = 0; j < Tk; ++j)
        if (!keep[i * Tk + j]) p[j] = kNegInf;
    T mx = kNegInf;
    for (int64_t j = 0; j < Tk; ++j) mx = std::max(mx, p[j]);
    T* oi = o + i * ldv;
    if (!softmax_row(p, Tk, mx)) {  // nothing to attend to
      for (int e = 0; e < DV; ++e) oi[e] = T(0);
      continue;
    }
    T acc[DV] = {};
    for (int64_t j = 0; j < Tk; ++j) {
      const T pj = p[j];
      const T* vj = v + j * ldv;
#pragma omp simd
      for (int e = 0; e < DV; ++e) acc[e] += pj * vj[e];
    }
    for (int e = 0; e < DV; ++e) oi[e] = acc[e];
  }
}

// attention_backward_bh for fixed head sizes and Tk <= kMaxTransposedKeys (dP from transposed V).
template <class T, int DK, int DV>
void attention_backward_bh_transposed(const T* q, const T* k, const T* v, const T* P,
                                      const T* dO, T* dq, T* dk, T* dv, int64_t Tq, int64_t Tk,
                                      int64_t ldq, int64_t ldv, T sc) {
  const int64_t ldt = round_up16(Tk);
  alignas(64) T vt[DV * kMaxTransposedKeys];
  alignas(64) T ds[kMaxTransposedKeys];
  transpose_rows<T, DV>(v, Tk, ldv, vt, ldt);
  for (int64_t i = 0; i < Tq; ++i) {
    const T* p = P + i * Tk;
    const T* doi = dO + i * ldv;
    // dP_ij = dO_i . v_j; dV_j += P_ij dO_i.
    row_times_transposed<T, DV>(doi, vt, ldt, ds);
    T dot = 0;
#pragma omp simd reduction(+ : dot)
    for (int64_t j = 0; j < Tk; ++j) dot += p[j] * ds[j];
    if (dv)
      for (int64_t j = 0; j < Tk; ++j) {
        const T pj = p[j];
        if (pj == T(0)) continue;
        T* dvj = dv + j * ldv;
#pragma omp simd
        for (int e = 0; e < DV; ++e) dvj[e] += pj * doi[e];
      }
    // dS_ij = P_ij (dP_ij - sum_l P_il dP_il), times sc for the q.k products.
    for (int64_t j = 0; j < Tk; ++j) ds[j] = sc * p[j] * (ds[j] - dot);
    const T* qi = q + i * ldq;
    if (dk)  // dK_j += dS_ij q_i.
      for (int64_t j = 0; j < Tk; ++j) {
        const T g = ds[j];
        if (g == T(0)) continue;
        T* dkj = dk + j * ldq;
#pragma omp simd
        for (int d = 0; d < DK; ++d) dkj[d] += g * qi[d];
      }
    if (dq) {  // dQ_i += sum_j dS_ij k_j.
      T acc[DK] = {};
      for (int64_t j = 0; j < Tk; ++j) {
        const T g = ds[j];
        const T* kj = k + j * ldq;
#pragma omp simd
        for (int d = 0; d < DK; ++d) acc[d] += g * kj[d];
      }
      T* dqi = dq + i * ldq;
      for (int d = 0; d < DK; ++d) dqi[d] += acc[d];
    }
  }
}

// Backward of one (batch, head); pointers offset as in the forward; dq/dk/dv may be null.
template <class T, int DK, int DV>
void attention_backward_bh(const T* q, const T* k, const T* v, const T* P, const T* dO, T* dq,
                           T* dk, T* dv, T* ds, int64_t Tq, int64_t Tk, int64_t dk_rt,
                           int64_t dv_rt, int64_t ldq, int64_t ldv, T sc) {
  const int64_t Dk = DK ? DK : dk_rt, Dv = DV ? DV : dv_rt;
  for (int64_t i = 0; i < Tq; ++i) {
    const T* p = P + i * Tk;
    const T* doi = dO + i * ldv;
    // dP_ij = dO_i . v_j ; dV_j += P_ij dO_i.
    T dot = 0;
    for (int64_t j = 0; j < Tk; ++j) {
      const T* vj = v + j * ldv;
      T s = 0;
#pragma omp simd reduction(+ : s)
      for (int64_t e = 0; e < Dv; ++e) s += doi[e] * vj[e];
      ds[j] = s;
      dot += p[j] * s;
      if (dv && p[j] != T(0)) {
        T* dvj = dv + j * ldv;
        const T pj = p[j];
        for (int64_t e = 0; e < Dv; ++e) dvj[e] += pj * doi[e];
      }
    }
    // dS_ij = P_ij (dP_ij - sum_l P_il dP_il), times sc for the q.k products.
    for (int64_t j = 0; j < Tk; ++j) ds[j] = sc * p[j] * (ds[j] - dot);
    const T* qi = q + i * ldq;
    // dK_j += dS_ij q_i.
    if (dk)
      for (int64_t j = 0; j < Tk; ++j) {
        const T g = ds[j];
        if (g == T(0)) continue;
        T* dkj = dk + j * ldq;
        for (int64_t d = 0; d < Dk; ++d) dkj[d] += g * qi[d];
      }
    // dQ_i += sum_j dS_ij k_j, in registers when DK is fixed.
    if (dq) {
      T* dqi = dq + i * ldq;
      if constexpr (DK > 0) {
        T acc[DK] = {};
        for (int64_t j = 0; j < Tk; ++j) {
          const T g = ds[j];
          const T* kj = k + j * ldq;
          for (int d = 0; d < DK; ++d) acc[d] += g * kj[d];
        }
        for (int d = 0; d < DK; ++d) dqi[d] += acc[d];
      } else {
        for (int64_t j = 0; j < Tk; ++j) {
          const T g = ds[j];
          const T* kj = k + j * ldq;
          for (int64_t d = 0; d < Dk; ++d) dqi[d] += g * kj[d];
        }
      }
    }
  }
}

template <class T>
Var<T> attention_impl(Var<T> q, Var<T> k, Var<T> v, int heads, Var<T> amask,
                      std::span<const uint8_t> keep, Shape keep_shape, int kind) {
  const char* who = "attention";
  Tape<T>& t = detail::tape_of(q, who);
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
  n.heads = H;
  n.head_dim = Dk;
  n.mask_batched = batched;
  n.mask_kind = kind;
  n.scalar = 1.0 / std::sqrt(static_cast<double>(Dk));
  n.aux = P;
  n.list = list;
  n.list_len = kind == 2 ? ms.numel() : 0;
  const T* Q = q.value();
  const T* K = k.value();
  const T* V = v.value();
  const T* M = kind == 1 ? amask.value() : nullptr;
  const int32_t* keepv = kind == 2 ? t.list(list) : nullptr;
  T* O = n.out;
  const T sc = static_cast<T>(n.scalar);
  const int64_t ldq = H * Dk, ldv = H * Dv;
  const int64_t work = B * H * Tq * Tk * (Dk + Dv);
  auto run = [&](auto dk_tag, auto dv_tag) {
    constexpr int DK = decltype(dk_tag)::value, DV = decltype(dv_tag)::value;
#pragma omp parallel for schedule(static) if (work >= kParallelAttnWork)
    for (int64_t bh = 0; bh < B * H; ++bh) {
      const int64_t b = bh / H, h = bh % H;
      const int64_t moff = batched ? b * Tq * Tk : 0;
      const T* qb = Q + b * Tq * ldq + h * Dk;
      const T* kb = K + b * Tk * ldq + h * Dk;
      const T* vb = V + b * Tk * ldv + h * Dv;
      T* ob = O + b * Tq * ldv + h * Dv;
      const T* mb = M ? M + moff : nullptr;
      const int32_t* keepb = keepv ? keepv + moff : nullptr;
      if constexpr (DK > 0 && DV > 0) {
        if (Tk <= kMaxTransposedKeys) {
          attention_forward_bh_transposed<T, DK, DV>(qb, kb, vb, ob, P + bh * Tq * Tk, mb, keepb,
                                                     Tq, Tk, ldq, ldv, sc);
          continue;
        }
      }
      attention_forward_bh<T, DK, DV>(qb, kb, vb, ob, P + bh * Tq * Tk, mb, keepb, Tq, Tk, Dk, Dv,
                                      ldq, ldv, sc);
    }
  };
  dispatch_head_dims(Dk, Dv, run);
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
  const int64_t H = n.heads, Dk = n.head_dim, Dv = nv.shape[2] / H;
  const int64_t ldq = H * Dk, ldv = H * Dv;
  const T* Q = nq.value;
  const T* K = nk.value;
  const T* V = nv.value;
  const T* P = n.aux;
  const T* dO = n.grad;
  const T sc = static_cast<T>(n.scalar);
  T* dSbuf = t.scratch(B * H * Tk);  // one row of dS per (b, h)
  const int64_t work = B * H * Tq * Tk * (Dk + Dv);
  auto run = [&](auto dk_tag, auto dv_tag) {
    constexpr int DK = decltype(dk_tag)::value, DV = decltype(dv_tag)::value;
#pragma omp parallel for schedule(static) if (work >= kParallelAttnWork)
    for (int64_t bh = 0; bh < B * H; ++bh) {
      const int64_t b = bh / H, h = bh % H;
      const int64_t oq = b * Tq * ldq + h * Dk, ok = b * Tk * ldq + h * Dk;
      const int64_t ov = b * Tk * ldv + h * Dv, oo = b * Tq * ldv + h * Dv;
      if constexpr (DK > 0 && DV > 0) {
        if (Tk <= kMaxTransposedKeys) {
          attention_backward_bh_transposed<T, DK, DV>(
              Q + oq, K + ok, V + ov, P + bh * Tq * Tk, dO + oo, dQ ? dQ + oq : nullptr,
              dK ? dK + ok : nullptr, dV ? dV + ov : nullptr, Tq, Tk, ldq, ldv, sc);
          continue;
        }
      }
      attention_backward_bh<T, DK, DV>(Q + oq, K + ok, V + ov, P + bh * Tq * Tk, dO + oo,
                                       dQ ? dQ + oq : nullptr, dK ? dK + ok : nullptr,
                                       dV ? dV + ov : nullptr, dSbuf + bh * Tk, Tq, Tk, Dk, Dv, ldq,
                                       ldv, sc);
    }
  };
  dispatch_head_dims(Dk, Dv, run);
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
