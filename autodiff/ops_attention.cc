// Fused multi-head scaled dot-product attention.
//
// Payload: in = {q, k, v, additive mask or -1}; heads = H, head_dim = Dk, mask_batched,
// mask_kind (0 none, 1 additive, 2 boolean); scalar = 1/sqrt(Dk); list = boolean mask
// (as int32); aux = probabilities P (B, H, Tq, Tk).
// c2_attention: in = {qkv}; heads = H, head_dim = Dk = 2 p (p = m / H copies of each block per
// head), cols = m; scalar = 1/sqrt(Dk); aux = P (B, H, T, T). The same kernels, reading each
// head's columns from the two Fourier blocks in place (HeadLayout with S = 2).
// Work is split over the B*H (batch, head) pairs: each writes only its own columns of the
// output and of dq, dk, dv, so threads never share an output and results do not depend on the
// thread count.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <type_traits>

#include "autodiff/act_math.h"
#include "autodiff/helper_thread.h"
#include "autodiff/kernels.h"
#include "autodiff/ops.h"

namespace symflow::ad {

using detail::fail;
using detail::grad_of;
using detail::input;

namespace {

constexpr int64_t kParallelAttnWork = 1 << 14;  // Tq*Tk*(Dk+Dv)*B*H multiply-adds
// Forward attentions of fewer than kHelperAttnWork multiply-adds (a batch-1 transformer's: 92 k)
// never open an OpenMP region: from kHelperAttnMinWork they share their heads with the helper
// thread (helper_thread.h), below it they run on the calling thread.
constexpr int64_t kHelperAttnWork = 1 << 19;
constexpr int64_t kHelperAttnMinWork = 1 << 16;

// heads(bh0, bh1, slot) for the (batch, head) pairs [bh0, bh1) of [0, BH), together covering
// them once, by the rule above for `work` multiply-adds; from kHelperAttnWork over OpenMP's
// threads (one pair a call; slot = omp_get_thread_num()), below it in two halves (slots 0 and 1)
// through run_in_two or one after the other. `slot` names the caller's scratch buffer.
template <class F>
void for_heads(int64_t BH, int64_t work, F&& heads) {
  if (work < kHelperAttnWork) {
    auto parts = [&](int part) { part == 0 ? heads(0, BH / 2, 0) : heads(BH / 2, BH, 1); };
    if (work >= kHelperAttnMinWork && BH >= 2) {
      run_in_two(PartsRef(parts));
    } else {
      parts(0);
      parts(1);
    }
    return;
  }
#pragma omp parallel for schedule(static) if (work >= kParallelAttnWork)
  for (int64_t bh = 0; bh < BH; ++bh) heads(bh, bh + 1, omp_get_thread_num());
}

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

// max_j a[j] over n entries (a multiple of 16): 16 lanes, then pairwise; -inf if all are.
// (x > m ? x : m is one vector max. A NaN score may or may not reach the maximum; either way
// it makes the row's sum, and so its probabilities, NaN.)
template <class T>
inline T lanes16_max(const T* a, int64_t n) {
  alignas(64) T m[16];
  for (int jj = 0; jj < 16; ++jj) m[jj] = a[jj];
  for (int64_t j0 = 16; j0 < n; j0 += 16) {
#pragma omp simd
    for (int jj = 0; jj < 16; ++jj) m[jj] = a[j0 + jj] > m[jj] ? a[j0 + jj] : m[jj];
  }
  for (int w = 8; w >= 1; w /= 2)
    for (int jj = 0; jj < w; ++jj) m[jj] = m[jj + w] > m[jj] ? m[jj + w] : m[jj];
  return m[0];
}

// The sum of 16 lanes, pairwise (a fixed order). Overwrites acc.
template <class T>
inline T lanes16_sum(T* acc) {
  for (int w = 8; w >= 1; w /= 2)
    for (int jj = 0; jj < w; ++jj) acc[jj] += acc[jj + w];
  return acc[0];
}

// Where a head's D columns lie in a row: with S = 1 (attention) one run of D columns; with
// S = 2 (c2_attention) two runs of D / 2, the second `seg` columns after the first. Column d of
// the head is at (d / (D / S)) * seg + d % (D / S).

// a (rows, ld) -> at (D, ldt): at[d * ldt + j] = a[j * ld + column d] for j < rows, zero for
// rows <= j < ldt.
template <class T, int D, int S>
void transpose_rows(const T* a, int64_t rows, int64_t ld, int64_t seg, T* at, int64_t ldt) {
  constexpr int Ds = D / S;
  for (int s = 0; s < S; ++s)
    for (int d = 0; d < Ds; ++d) {
      T* row = at + (s * Ds + d) * ldt;
      const T* col = a + s * seg + d;
      for (int64_t j = 0; j < rows; ++j) row[j] = col[j * ld];
      for (int64_t j = rows; j < ldt; ++j) row[j] = T(0);
    }
}

// Query rows are taken NR at a time (fewer for wide heads, so that the sums stay in registers):
// every key and value loaded serves NR rows, and the rows' sums are independent chains of
// multiply-adds (one chain per row was bound by the multiply-add latency).
template <int D>
constexpr int row_block() {
  return D <= 16 ? 4 : D <= 32 ? 2 : 1;
}

// s[r kMaxTransposedKeys + j] = sum_d x_r[column d] at[d ldt + j] for the NR rows x_r = x + r ld
// and j < ldt (a multiple of 16).
template <class T, int D, int S, int NR>
inline void rows_times_transposed(const T* x, int64_t ld, int64_t seg, const T* at, int64_t ldt,
                                  T* s) {
  constexpr int Ds = D / S;
  for (int64_t j0 = 0; j0 < ldt; j0 += 16) {
    T acc[NR][16] = {};
    for (int sg = 0; sg < S; ++sg)
      for (int d = 0; d < Ds; ++d) {
        const T* row = at + (sg * Ds + d) * ldt + j0;
        for (int r = 0; r < NR; ++r) {
          const T xd = x[r * ld + sg * seg + d];
#pragma omp simd
          for (int jj = 0; jj < 16; ++jj) acc[r][jj] += xd * row[jj];
        }
      }
    for (int r = 0; r < NR; ++r)
      for (int jj = 0; jj < 16; ++jj) s[r * kMaxTransposedKeys + j0 + jj] = acc[r][jj];
  }
}

// o_r[column e] = (or += with kAdd) sum_{j < n} w[r ldw + j] y_j[column e] for r < NR, with the
// rows y_j = y + j ldy and o_r = o + r ldo.
template <class T, int D, int S, int NR, bool kAdd>
inline void rows_times_rows(const T* w, int64_t ldw, int64_t n, const T* y, int64_t ldy,
                            int64_t segy, T* o, int64_t ldo, int64_t sego) {
  constexpr int Ds = D / S;
  T acc[NR][D] = {};
  for (int64_t j = 0; j < n; ++j) {
    const T* yj = y + j * ldy;
    for (int r = 0; r < NR; ++r) {
      const T wr = w[r * ldw + j];
      for (int sg = 0; sg < S; ++sg) {
#pragma omp simd
        for (int e = 0; e < Ds; ++e) acc[r][sg * Ds + e] += wr * yj[sg * segy + e];
      }
    }
  }
  for (int r = 0; r < NR; ++r)
    for (int sg = 0; sg < S; ++sg)
      for (int e = 0; e < Ds; ++e) {
        T& out = o[r * ldo + sg * sego + e];
        out = kAdd ? out + acc[r][sg * Ds + e] : acc[r][sg * Ds + e];
      }
}

// y_j[column e] += sum_{r < NR} w[r ldw + j] x_r[column e] for j < n (rows y_j = y + j ldy,
// x_r = x + r ldx); keys whose NR weights are all 0 (masked out) are skipped.
template <class T, int D, int S, int NR>
inline void add_rows_outer(const T* w, int64_t ldw, int64_t n, const T* x, int64_t ldx,
                           int64_t segx, T* y, int64_t ldy, int64_t segy) {
  constexpr int Ds = D / S;
  for (int64_t j = 0; j < n; ++j) {
    bool any = false;
    for (int r = 0; r < NR; ++r) any = any || w[r * ldw + j] != T(0);
    if (!any) continue;
    T acc[D] = {};
    for (int r = 0; r < NR; ++r) {
      const T wr = w[r * ldw + j];
      for (int sg = 0; sg < S; ++sg) {
#pragma omp simd
        for (int e = 0; e < Ds; ++e) acc[sg * Ds + e] += wr * x[r * ldx + sg * segx + e];
      }
    }
    T* yj = y + j * ldy;
    for (int sg = 0; sg < S; ++sg) {
#pragma omp simd
      for (int e = 0; e < Ds; ++e) yj[sg * segy + e] += acc[sg * Ds + e];
    }
  }
}

// Calls f(integral_constant<int, NR>{}, i0) for the row blocks of NR rows covering [0, rows),
// then for the remaining rows one at a time.
template <int NR, class F>
inline void for_row_blocks(int64_t rows, F&& f) {
  int64_t i0 = 0;
  for (; i0 + NR <= rows; i0 += NR) f(std::integral_constant<int, NR>{}, i0);
  for (; i0 < rows; ++i0) f(std::integral_constant<int, 1>{}, i0);
}

// The row strides and segment offsets (S = 2) of q and k (and dq, dk), of v (and dv) and of the
// output (and dO).
struct HeadLayout {
  int64_t ldq, ldv, ldo;
  int64_t segq = 0, segv = 0, sego = 0;
};

// attention_forward_bh for fixed head sizes and Tk <= kMaxTransposedKeys: the same results up to
// the order of each dot product's additions.
template <class T, int DK, int DV, int S>
void attention_forward_bh_transposed(const T* q, const T* k, const T* v, T* o, T* P, const T* mask,
                                     const int32_t* keep, int64_t Tq, int64_t Tk,
                                     const HeadLayout& L, T sc) {
  constexpr int NR = row_block<(DK > DV ? DK : DV)>();
  const int64_t ldt = round_up16(Tk);
  alignas(64) T kt[DK * kMaxTransposedKeys];
  alignas(64) T s[NR * kMaxTransposedKeys];
  transpose_rows<T, DK, S>(k, Tk, L.ldq, L.segq, kt, ldt);
  constexpr T kNegInf = -std::numeric_limits<T>::infinity();
  for_row_blocks<NR>(Tq, [&](auto nr, int64_t i0) {
    constexpr int R = decltype(nr)::value;
    rows_times_transposed<T, DK, S, R>(q + i0 * L.ldq, L.ldq, L.segq, kt, ldt, s);
    for (int r = 0; r < R; ++r) {
      const int64_t i = i0 + r;
      T* sr = s + r * kMaxTransposedKeys;
      // S_ij = sc q_i . k_j + mask_ij; P_i = softmax(S_i), on the row padded to ldt with -inf
      // (whole vectors, no scalar tail), then stored.
      // The masks are tested outside the loops: a vectorised `keep && !keep[j]` became a
      // masked load from keep's address even when keep is null, and a masked load from an
      // invalid address with an all-false mask takes a microcode assist (half the kernel's time).
      if (mask) {
        for (int64_t j = 0; j < Tk; ++j) sr[j] = sr[j] * sc + mask[i * Tk + j];
      } else {
#pragma omp simd
        for (int64_t j = 0; j < ldt; ++j) sr[j] *= sc;
      }
      if (keep)
        for (int64_t j = 0; j < Tk; ++j)
          if (!keep[i * Tk + j]) sr[j] = kNegInf;
      for (int64_t j = Tk; j < ldt; ++j) sr[j] = kNegInf;
      // The row's maximum and sum over 16 lanes (ldt is a multiple of 16), then the lanes
      // pairwise: `omp simd reduction(max)` compiled to a serial chain of scalar maxima here
      // (GCC 12), a quarter of the kernel's time, and the sum's lanes were added one by one.
      const T mx = lanes16_max(sr, ldt);
      T* p = P + i * Tk;
      if (mx == kNegInf) {  // nothing to attend to: P_i = 0 and O_i = 0 below
        for (int64_t j = 0; j < Tk; ++j) p[j] = T(0);
        continue;
      }
      alignas(64) T acc[16] = {};
      for (int64_t j0 = 0; j0 < ldt; j0 += 16) {
#pragma omp simd
        for (int jj = 0; jj < 16; ++jj) {
          // the padding and masked-out scores: exactly 0
          const T e = detail::exp_of(sr[j0 + jj] - mx);
          sr[j0 + jj] = e;
          acc[jj] += e;
        }
      }
      const T inv = T(1) / lanes16_sum(acc);
#pragma omp simd
      for (int64_t j = 0; j < Tk; ++j) p[j] = sr[j] * inv;
    }
    // O_i = sum_j P_ij v_j.
    rows_times_rows<T, DV, S, R, false>(P + i0 * Tk, Tk, Tk, v, L.ldv, L.segv, o + i0 * L.ldo,
                                        L.ldo, L.sego);
  });
}

// attention_backward_bh for fixed head sizes and Tk <= kMaxTransposedKeys (dP from transposed V).
template <class T, int DK, int DV, int S>
void attention_backward_bh_transposed(const T* q, const T* k, const T* v, const T* P, const T* dO,
                                      T* dq, T* dk, T* dv, int64_t Tq, int64_t Tk,
                                      const HeadLayout& L, T sc) {
  constexpr int NR = row_block<(DK > DV ? DK : DV)>();
  const int64_t ldt = round_up16(Tk);
  alignas(64) T vt[DV * kMaxTransposedKeys];
  alignas(64) T ds[NR * kMaxTransposedKeys];
  transpose_rows<T, DV, S>(v, Tk, L.ldv, L.segv, vt, ldt);
  for_row_blocks<NR>(Tq, [&](auto nr, int64_t i0) {
    constexpr int R = decltype(nr)::value;
    const T* p0 = P + i0 * Tk;
    // dP_ij = dO_i . v_j; dV_j += P_ij dO_i.
    rows_times_transposed<T, DV, S, R>(dO + i0 * L.ldo, L.ldo, L.sego, vt, ldt, ds);
    if (dv)
      add_rows_outer<T, DV, S, R>(p0, Tk, Tk, dO + i0 * L.ldo, L.ldo, L.sego, dv, L.ldv, L.segv);
    // dS_ij = P_ij (dP_ij - sum_l P_il dP_il), times sc for the q.k products.
    for (int r = 0; r < R; ++r) {
      const T* p = p0 + r * Tk;
      T* dsr = ds + r * kMaxTransposedKeys;
      T dot = 0;
#pragma omp simd reduction(+ : dot)
      for (int64_t j = 0; j < Tk; ++j) dot += p[j] * dsr[j];
      for (int64_t j = 0; j < Tk; ++j) dsr[j] = sc * p[j] * (dsr[j] - dot);
    }
    // dK_j += dS_ij q_i; dQ_i += sum_j dS_ij k_j.
    if (dk)
      add_rows_outer<T, DK, S, R>(ds, kMaxTransposedKeys, Tk, q + i0 * L.ldq, L.ldq, L.segq, dk,
                                  L.ldq, L.segq);
    if (dq)
      rows_times_rows<T, DK, S, R, true>(ds, kMaxTransposedKeys, Tk, k, L.ldq, L.segq,
                                         dq + i0 * L.ldq, L.ldq, L.segq);
  });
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
  const HeadLayout layout{ldq, ldv, ldv};
  const int64_t work = B * H * Tq * Tk * (Dk + Dv);
  auto run = [&](auto dk_tag, auto dv_tag) {
    constexpr int DK = decltype(dk_tag)::value, DV = decltype(dv_tag)::value;
    for_heads(B * H, work, [&](int64_t bh0, int64_t bh1, int) {
      for (int64_t bh = bh0; bh < bh1; ++bh) {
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
            attention_forward_bh_transposed<T, DK, DV, 1>(qb, kb, vb, ob, P + bh * Tq * Tk, mb,
                                                          keepb, Tq, Tk, layout, sc);
            continue;
          }
        }
        attention_forward_bh<T, DK, DV>(qb, kb, vb, ob, P + bh * Tq * Tk, mb, keepb, Tq, Tk, Dk, Dv,
                                        ldq, ldv, sc);
      }
    });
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
  const HeadLayout layout{ldq, ldv, ldv};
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
          attention_backward_bh_transposed<T, DK, DV, 1>(
              Q + oq, K + ok, V + ov, P + bh * Tq * Tk, dO + oo, dQ ? dQ + oq : nullptr,
              dK ? dK + ok : nullptr, dV ? dV + ov : nullptr, Tq, Tk, layout, sc);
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

// ---- c2_attention ----------------------------------------------------------------------------

namespace {

// The generic kernels (head sizes other than 16, 32, 64, or more than kMaxTransposedKeys tokens)
// read contiguous heads: c2_attention copies a head's rows out of the two blocks (and adds its
// gradients back) through per-thread buffers on the tape.
// src rows (ld apart) with columns [0, half) and [seg, seg + half) -> dst (rows, 2 half).
template <class T>
void pack_head(const T* src, int64_t rows, int64_t ld, int64_t seg, int64_t half, T* dst) {
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t d = 0; d < half; ++d) {
      dst[r * 2 * half + d] = src[r * ld + d];
      dst[r * 2 * half + half + d] = src[r * ld + seg + d];
    }
}

// The inverse of pack_head: dst = src, or dst += src with kAdd.
template <bool kAdd, class T>
void unpack_head(const T* src, int64_t rows, int64_t ld, int64_t seg, int64_t half, T* dst) {
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t d = 0; d < half; ++d) {
      T* a = dst + r * ld + d;
      T* b = dst + r * ld + seg + d;
      const T x = src[r * 2 * half + d], y = src[r * 2 * half + half + d];
      if constexpr (kAdd) {
        *a += x;
        *b += y;
      } else {
        *a = x;
        *b = y;
      }
    }
}

bool c2_fixed_kernels(int64_t D, int64_t Tn) {
  return (D == 16 || D == 32 || D == 64) && Tn <= kMaxTransposedKeys;
}

// The (batch, head) loop shared by c2_attention's forward and backward: qkv (B, Tn, 6 m) and the
// output (B, Tn, 2 m) in the Fourier layout, H heads of p = m / H columns of each block (head
// size D = 2 p).
struct C2Heads {
  int64_t B, Tn, m, H;
  int64_t p() const { return m / H; }
  int64_t D() const { return 2 * p(); }
  // q, k, v of a head: two runs of p columns 3 m apart in rows of 6 m; its output two runs m
  // apart in rows of 2 m.
  HeadLayout layout() const { return {6 * m, 6 * m, 2 * m, 3 * m, 3 * m, m}; }
  // Per-thread buffers of `per` entries for the generic kernels (null for the fixed ones): one
  // per OpenMP thread, and at least the two of run_in_two's parts.
  template <class T>
  T* buffers(Tape<T>& t, int64_t per) const {
    return c2_fixed_kernels(D(), Tn) ? nullptr
                                     : t.scratch(per * std::max(2, omp_get_max_threads()));
  }
  // f(d_tag, bh, offset of the head in qkv, offset in the output, this thread's buffer) for
  // every (batch, head), over the threads when the work is large enough; d_tag is
  // dispatch_head_dims's head size (0 for the generic kernels).
  // Below kHelperAttnWork (batch-1 sampling) no OpenMP region, as in the plain attention.
  template <class T, class F>
  void run(T* buf, int64_t per, F&& f) const {
    const int64_t work = B * H * Tn * Tn * 2 * D();
    dispatch_head_dims(D(), D(), [&](auto d_tag, auto) {
      for_heads(B * H, work, [&](int64_t bh0, int64_t bh1, int slot) {
        T* w = buf ? buf + per * slot : nullptr;
        for (int64_t bh = bh0; bh < bh1; ++bh) {
          const int64_t b = bh / H, h = bh % H;
          f(d_tag, bh, b * Tn * 6 * m + h * p(), b * Tn * 2 * m + h * p(), w);
        }
      });
    });
  }
};

}  // namespace

template <class T>
Var<T> c2_attention(Var<T> qkv, int heads) {
  const char* who = "c2_attention";
  Tape<T>& t = detail::tape_of(qkv, who);
  const Shape& s = qkv.shape();
  if (s.rank != 3 || s[2] < 6 || s[2] % 6 != 0)
    fail(who, "qkv must be (B, T, 6 m) = [q0 | k0 | v0 | q1 | k1 | v1], got " + s.str());
  const int64_t B = s[0], Tn = s[1], m = s[2] / 6;
  if (heads <= 0 || m % heads != 0)
    fail(who, "heads = " + std::to_string(heads) +
                  " must divide the block width m = " + std::to_string(m) + " of qkv " + s.str());
  const C2Heads heads_of{B, Tn, m, heads};
  const int64_t H = heads, p = heads_of.p(), D = heads_of.D();
  Var<T> y = t.record(Op::kC2Attention, Shape{B, Tn, 2 * m}, {qkv}, who);
  T* P = t.scratch(B * H * Tn * Tn);
  const int64_t per = 4 * Tn * D;  // the generic kernels' buffers: q, k, v, o of one head
  T* buf = heads_of.buffers(t, per);
  Node<T>& n = t.node(y.id);
  n.heads = static_cast<int32_t>(H);
  n.head_dim = D;
  n.cols = m;
  n.scalar = 1.0 / std::sqrt(static_cast<double>(D));
  n.aux = P;
  const T* X = qkv.value();
  T* O = n.out;
  const T sc = static_cast<T>(n.scalar);
  const HeadLayout L = heads_of.layout();
  heads_of.run(buf, per, [&](auto d_tag, int64_t bh, int64_t ox, int64_t oo, T* w) {
    constexpr int DK = decltype(d_tag)::value;
    const T* xb = X + ox;
    T* ob = O + oo;
    T* Pb = P + bh * Tn * Tn;
    if constexpr (DK > 0) {
      if (Tn <= kMaxTransposedKeys) {
        attention_forward_bh_transposed<T, DK, DK, 2>(xb, xb + m, xb + 2 * m, ob, Pb, nullptr,
                                                      nullptr, Tn, Tn, L, sc);
        return;
      }
    }
    T *qc = w, *kc = w + Tn * D, *vc = w + 2 * Tn * D, *oc = w + 3 * Tn * D;
    pack_head(xb, Tn, 6 * m, 3 * m, p, qc);
    pack_head(xb + m, Tn, 6 * m, 3 * m, p, kc);
    pack_head(xb + 2 * m, Tn, 6 * m, 3 * m, p, vc);
    attention_forward_bh<T, DK, DK>(qc, kc, vc, oc, Pb, nullptr, nullptr, Tn, Tn, D, D, D, D, sc);
    unpack_head<false>(oc, Tn, 2 * m, m, p, ob);
  });
  return y;
}

template <class T>
void detail::bw_c2_attention(Tape<T>& t, const Node<T>& n) {
  // attention's backward per (batch, head), q, k, v and their gradients in the blocks of qkv.
  const Node<T>& nx = *input(t, n, 0);
  // Unless another op has written dqkv already, every (batch, head) zeroes its own columns
  // (in cache, in parallel) instead of a memset of the whole gradient before.
  T beta = 1;
  T* dX = detail::grad_gemm_of(t, n, 0, &beta);
  if (!dX) return;
  const bool zero = beta == T(0);
  const C2Heads heads_of{nx.shape[0], nx.shape[1], n.cols, n.heads};
  const int64_t Tn = heads_of.Tn, m = heads_of.m, p = heads_of.p(), D = heads_of.D();
  const T* X = nx.value;
  const T* P = n.aux;
  const T* dO = n.grad;
  const T sc = static_cast<T>(n.scalar);
  const HeadLayout L = heads_of.layout();
  // The generic kernels' buffers: q, k, v, dO, dq, dk, dv of one head and a row of dS.
  const int64_t per = 7 * Tn * D + Tn;
  T* buf = heads_of.buffers(t, per);
  heads_of.run(buf, per, [&](auto d_tag, int64_t bh, int64_t ox, int64_t oo, T* w) {
    constexpr int DK = decltype(d_tag)::value;
    const T* xb = X + ox;
    T* dxb = dX + ox;
    const T* Pb = P + bh * Tn * Tn;
    if (zero) {  // p = DK / 2 entries at 6 places of each row (a loop of fixed size)
      for (int64_t r = 0; r < Tn; ++r)
        for (int64_t c = 0; c < 6; ++c) {
          T* z = dxb + r * 6 * m + c * m;
          if constexpr (DK > 0) {
#pragma omp simd
            for (int d = 0; d < DK / 2; ++d) z[d] = T(0);
          } else {
            for (int64_t d = 0; d < p; ++d) z[d] = T(0);
          }
        }
    }
    if constexpr (DK > 0) {
      if (Tn <= kMaxTransposedKeys) {
        attention_backward_bh_transposed<T, DK, DK, 2>(xb, xb + m, xb + 2 * m, Pb, dO + oo, dxb,
                                                       dxb + m, dxb + 2 * m, Tn, Tn, L, sc);
        return;
      }
    }
    const int64_t e = Tn * D;
    T *qc = w, *kc = w + e, *vc = w + 2 * e, *doc = w + 3 * e;
    T *dqc = w + 4 * e, *dkc = w + 5 * e, *dvc = w + 6 * e, *ds = w + 7 * e;
    pack_head(xb, Tn, 6 * m, 3 * m, p, qc);
    pack_head(xb + m, Tn, 6 * m, 3 * m, p, kc);
    pack_head(xb + 2 * m, Tn, 6 * m, 3 * m, p, vc);
    pack_head(dO + oo, Tn, 2 * m, m, p, doc);
    std::fill(dqc, dqc + 3 * e, T(0));
    attention_backward_bh<T, DK, DK>(qc, kc, vc, Pb, doc, dqc, dkc, dvc, ds, Tn, Tn, D, D, D, D,
                                     sc);
    unpack_head<true>(dqc, Tn, 6 * m, 3 * m, p, dxb);
    unpack_head<true>(dkc, Tn, 6 * m, 3 * m, p, dxb + m);
    unpack_head<true>(dvc, Tn, 6 * m, 3 * m, p, dxb + 2 * m);
  });
}

#define SYMFLOW_INSTANTIATE(T)                                                                \
  template Var<T> attention<T>(Var<T>, Var<T>, Var<T>, int);                                  \
  template Var<T> attention<T>(Var<T>, Var<T>, Var<T>, int, Var<T>);                          \
  template Var<T> attention<T>(Var<T>, Var<T>, Var<T>, int, std::span<const uint8_t>, Shape); \
  template void detail::bw_attention<T>(Tape<T>&, const Node<T>&);                            \
  template Var<T> c2_attention<T>(Var<T>, int);                                               \
  template void detail::bw_c2_attention<T>(Tape<T>&, const Node<T>&);
SYMFLOW_INSTANTIATE(float)
SYMFLOW_INSTANTIATE(double)
#undef SYMFLOW_INSTANTIATE

}  // namespace symflow::ad
