// Shape ops: reshape, detach, transpose, concat, slice, index_select, gather_cols.
#include <cstring>
#include <string>

#include "autodiff/kernels.h"
#include "autodiff/ops.h"

namespace symflow::ad {

using detail::fail;
using detail::grad_of;
using detail::input;
using detail::kParallelElems;

// ---- reshape: aliases x (value and gradient); backward is a no-op ------------------------------

template <class T>
Var<T> reshape(Var<T> x, Shape shape) {
  Tape<T>& t = detail::tape_of(x, "reshape");
  if (shape.numel() != x.numel())
    fail("reshape", "cannot reshape " + x.shape().str() + " (" + std::to_string(x.numel()) +
                        " elements) to " + shape.str());
  return t.record_alias(Op::kReshape, shape, x, "reshape");
}

// ---- detach: a constant copy of x's value -------------------------------------------------------

template <class T>
Var<T> detach(Var<T> x) {
  Tape<T>& t = detail::tape_of(x, "detach");
  return t.constant(x.value(), x.shape());
}

// ---- transpose: swaps two axes. Payload: axis, axis2 = the axes (in x's rank) ------------------

namespace {

// dst = src with axes a0 and a1 swapped (dst += when accumulate). src has shape s.
template <class T>
void swap_axes(const T* src, const Shape& s, int a0, int a1, T* dst, bool accumulate) {
  // Pad to 4-D with leading ones.
  int64_t d[4] = {1, 1, 1, 1};
  const int pad = 4 - s.rank;
  for (int k = 0; k < s.rank; ++k) d[pad + k] = s.dim[k];
  a0 += pad;
  a1 += pad;
  int64_t stride[4];
  stride[3] = 1;
  for (int k = 2; k >= 0; --k) stride[k] = stride[k + 1] * d[k + 1];
  // Output dims and, for each output axis, the source stride it walks.
  int64_t od[4] = {d[0], d[1], d[2], d[3]};
  int64_t os[4] = {stride[0], stride[1], stride[2], stride[3]};
  std::swap(od[a0], od[a1]);
  std::swap(os[a0], os[a1]);
  const int64_t total = od[0] * od[1] * od[2] * od[3];
#pragma omp parallel for collapse(2) schedule(static) if (total >= kParallelElems)
  for (int64_t i0 = 0; i0 < od[0]; ++i0)
    for (int64_t i1 = 0; i1 < od[1]; ++i1)
      for (int64_t i2 = 0; i2 < od[2]; ++i2) {
        const T* sp = src + i0 * os[0] + i1 * os[1] + i2 * os[2];
        T* dp = dst + ((i0 * od[1] + i1) * od[2] + i2) * od[3];
        if (accumulate)
          for (int64_t i3 = 0; i3 < od[3]; ++i3) dp[i3] += sp[i3 * os[3]];
        else
          for (int64_t i3 = 0; i3 < od[3]; ++i3) dp[i3] = sp[i3 * os[3]];
      }
}

}  // namespace

template <class T>
Var<T> transpose(Var<T> x, int a0, int a1) {
  Tape<T>& t = detail::tape_of(x, "transpose");
  const Shape& s = x.shape();
  if (s.rank < 2 || a0 < 0 || a1 < 0 || a0 >= s.rank || a1 >= s.rank || a0 == a1)
    fail("transpose", "axes " + std::to_string(a0) + ", " + std::to_string(a1) +
                          " invalid for shape " + s.str() + " (need two distinct axes)");
  Shape so = s;
  std::swap(so.dim[a0], so.dim[a1]);
  Var<T> y = t.record(Op::kTranspose, so, {x}, "transpose");
  Node<T>& n = t.node(y.id);
  n.axis = a0;
  n.axis2 = a1;
  swap_axes(x.value(), s, a0, a1, n.out, false);
  return y;
}

template <class T>
Var<T> transpose(Var<T> x) {
  if (x.valid() && x.shape().rank != 2)
    fail("transpose",
         "transpose(x) expects 2-D, got " + x.shape().str() + "; use transpose(x, a0, a1)");
  return transpose(x, 0, 1);
}

template <class T>
void detail::bw_transpose(Tape<T>& t, const Node<T>& n) {
  // y = swap(x, a0, a1): dx += swap(dy, a0, a1).
  T* dx = grad_of(t, n, 0);
  if (dx)
    swap_axes<T>(n.grad, n.shape, static_cast<int>(n.axis), static_cast<int>(n.axis2), dx, true);
}

// ---- concat: list = input ids; outer, inner, axis -------------------------

template <class T>
Var<T> concat(std::span<const Var<T>> xs, int axis) {
  if (xs.empty()) fail("concat", "no inputs");
  Tape<T>& t = detail::tape_of(xs[0], "concat");
  const Shape& s0 = xs[0].shape();
  if (axis < 0 || axis >= s0.rank)
    fail("concat", "axis " + std::to_string(axis) + " out of range for shape " + s0.str());
  Shape so = s0;
  so.dim[axis] = 0;
  bool rg = false;
  for (std::size_t k = 0; k < xs.size(); ++k) {
    if (xs[k].tape != &t) fail("concat", "input " + std::to_string(k) + " from another tape");
    t.check(xs[k], "concat");
    const Shape& s = xs[k].shape();
    bool ok = s.rank == s0.rank;
    for (int d = 0; ok && d < s.rank; ++d) ok = d == axis || s.dim[d] == s0.dim[d];
    if (!ok)
      fail("concat", "input " + std::to_string(k) + " has shape " + s.str() +
                         ", incompatible with input 0 " + s0.str() + " along axis " +
                         std::to_string(axis));
    so.dim[axis] += s.dim[axis];
    rg = rg || t.requires_grad(xs[k]);
  }
  int64_t outer = 1, inner = 1;
  for (int d = 0; d < axis; ++d) outer *= s0.dim[d];
  for (int d = axis + 1; d < s0.rank; ++d) inner *= s0.dim[d];
  // Input ids go to the list store (appended one by one, so they are contiguous).
  int64_t list = -1;
  for (std::size_t k = 0; k < xs.size(); ++k) {
    const int32_t id = xs[k].id;
    const int64_t off = t.push_list(&id, 1);
    if (k == 0) list = off;
  }
  Var<T> y = t.record(Op::kConcat, so, {}, "concat");
  T* grad = (rg && t.grad_enabled()) ? t.scratch(so.numel()) : nullptr;
  Node<T>& n = t.node(y.id);
  n.list = list;
  n.list_len = static_cast<int64_t>(xs.size());
  n.outer = outer;
  n.inner = inner;
  n.axis = axis;
  if (grad) {
    n.requires_grad = true;
    n.grad = grad;
    n.zero_grad = true;
  }
  const int64_t row = so.dim[axis] * inner;
  int64_t off = 0;
  for (std::size_t k = 0; k < xs.size(); ++k) {
    const int64_t len = xs[k].shape().dim[axis] * inner;
    const T* src = xs[k].value();
    for (int64_t o = 0; o < outer; ++o)
      std::memcpy(n.out + o * row + off, src + o * len, sizeof(T) * len);
    off += len;
  }
  return y;
}

template <class T>
Var<T> concat(std::initializer_list<Var<T>> xs, int axis) {
  return concat(std::span<const Var<T>>(xs.begin(), xs.size()), axis);
}

template <class T>
void detail::bw_concat(Tape<T>& t, const Node<T>& n) {
  // y[o, off_k + i] = x_k[o, i]: dx_k[o, i] += dy[o, off_k + i].
  const int64_t outer = n.outer, inner = n.inner;
  const int axis = static_cast<int>(n.axis);
  const int64_t row = n.shape.dim[axis] * inner;
  int64_t off = 0;
  for (int64_t k = 0; k < n.list_len; ++k) {
    const int32_t id = t.list(n.list)[k];
    const int64_t len = t.node(id).shape.dim[axis] * inner;
    T* dx = t.grad_accum(id);
    if (dx)
      for (int64_t o = 0; o < outer; ++o) {
        const T* g = n.grad + o * row + off;
        T* d = dx + o * len;
        for (int64_t i = 0; i < len; ++i) d[i] += g[i];
      }
    off += len;
  }
}

// ---- slice: outer, mid = axis size of x, inner, start ------------------

template <class T>
Var<T> slice(Var<T> x, int axis, int64_t start, int64_t len) {
  Tape<T>& t = detail::tape_of(x, "slice");
  const Shape& s = x.shape();
  if (axis < 0 || axis >= s.rank)
    fail("slice", "axis " + std::to_string(axis) + " out of range for shape " + s.str());
  if (start < 0 || len < 0 || start + len > s.dim[axis])
    fail("slice", "range [" + std::to_string(start) + ", " + std::to_string(start + len) +
                      ") outside axis " + std::to_string(axis) + " of shape " + s.str());
  Shape so = s;
  so.dim[axis] = len;
  int64_t outer = 1, inner = 1;
  for (int d = 0; d < axis; ++d) outer *= s.dim[d];
  for (int d = axis + 1; d < s.rank; ++d) inner *= s.dim[d];
  Var<T> y = t.record(Op::kSlice, so, {x}, "slice");
  Node<T>& n = t.node(y.id);
  n.outer = outer;
  n.mid = s.dim[axis];
  n.inner = inner;
  n.start = start;
  const T* src = x.value();
  for (int64_t o = 0; o < outer; ++o)
    std::memcpy(n.out + o * len * inner, src + (o * s.dim[axis] + start) * inner,
                sizeof(T) * len * inner);
  return y;
}

template <class T>
void detail::bw_slice(Tape<T>& t, const Node<T>& n) {
  // y[o, c, i] = x[o, start + c, i].
  T* dx = grad_of(t, n, 0);
  if (!dx) return;
  const int64_t outer = n.outer, full = n.mid, inner = n.inner, start = n.start;
  const int64_t len = n.shape.numel() / std::max<int64_t>(outer, 1);
  for (int64_t o = 0; o < outer; ++o) {
    const T* g = n.grad + o * len;
    T* d = dx + (o * full + start) * inner;
    for (int64_t i = 0; i < len; ++i) d[i] += g[i];
  }
}

// ---- index_select: list = index (M); inner (elements per row) ---------------------------

template <class T>
Var<T> index_select(Var<T> x, std::span<const int32_t> index) {
  Tape<T>& t = detail::tape_of(x, "index_select");
  const Shape& s = x.shape();
  if (s.rank < 1) fail("index_select", "x must have rank >= 1, got " + s.str());
  const int64_t N = s.dim[0];
  for (std::size_t m = 0; m < index.size(); ++m)
    if (index[m] < 0 || index[m] >= N)
      fail("index_select", "index[" + std::to_string(m) + "] = " + std::to_string(index[m]) +
                               " outside [0, " + std::to_string(N) + ") for x " + s.str());
  Shape so = s;
  so.dim[0] = static_cast<int64_t>(index.size());
  const int64_t inner = N ? s.numel() / N : 0;
  const int64_t list = t.push_list(index.data(), static_cast<int64_t>(index.size()));
  Var<T> y = t.record(Op::kIndexSelect, so, {x}, "index_select");
  Node<T>& n = t.node(y.id);
  n.list = list;
  n.list_len = static_cast<int64_t>(index.size());
  n.inner = inner;
  const T* src = x.value();
  for (std::size_t m = 0; m < index.size(); ++m)
    std::memcpy(n.out + m * inner, src + index[m] * inner, sizeof(T) * inner);
  return y;
}

template <class T>
void detail::bw_index_select(Tape<T>& t, const Node<T>& n) {
  // y[m] = x[index[m]]: dx[index[m]] += dy[m], in order m = 0, 1, ... (deterministic).
  T* dx = grad_of(t, n, 0);
  if (!dx) return;
  const int64_t inner = n.inner;
  const int32_t* index = t.list(n.list);
  for (int64_t m = 0; m < n.list_len; ++m) {
    const T* g = n.grad + m * inner;
    T* d = dx + index[m] * inner;
    for (int64_t i = 0; i < inner; ++i) d[i] += g[i];
  }
}

// ---- gather_cols: list = perm (M) then sign (M); rows = R, cols = D (x's last axis) -----

template <class T>
Var<T> gather_cols(Var<T> x, std::span<const int32_t> perm, std::span<const int8_t> sign) {
  Tape<T>& t = detail::tape_of(x, "gather_cols");
  const Shape& s = x.shape();
  if (s.rank < 1) fail("gather_cols", "x must have rank >= 1, got " + s.str());
  const int64_t D = s.dim[s.rank - 1];
  const int64_t M = static_cast<int64_t>(perm.size());
  if (static_cast<int64_t>(sign.size()) != M)
    fail("gather_cols",
         std::to_string(M) + " indices but " + std::to_string(sign.size()) + " signs");
  for (int64_t i = 0; i < M; ++i) {
    if (perm[i] < 0 || perm[i] >= D)
      fail("gather_cols", "perm[" + std::to_string(i) + "] = " + std::to_string(perm[i]) +
                              " outside [0, " + std::to_string(D) + ") for x " + s.str());
    if (sign[i] != 1 && sign[i] != -1)
      fail("gather_cols",
           "sign[" + std::to_string(i) + "] = " + std::to_string(sign[i]) + " is not +1 or -1");
  }
  const int64_t list = t.push_list(perm.data(), M);
  for (int64_t i = 0; i < M; ++i) {
    const int32_t sg = sign[i];
    t.push_list(&sg, 1);
  }
  Shape so = s;
  so.dim[s.rank - 1] = M;
  const int64_t R = D ? s.numel() / D : 0;
  Var<T> y = t.record(Op::kGatherCols, so, {x}, "gather_cols");
  Node<T>& n = t.node(y.id);
  n.list = list;
  n.list_len = M;
  n.rows = R;
  n.cols = D;
  const int32_t* p = t.list(list);
  const int32_t* sg = p + M;
  const T* src = x.value();
  T* o = n.out;
#pragma omp parallel for schedule(static) if (R * M >= kParallelElems)
  for (int64_t r = 0; r < R; ++r)
    for (int64_t i = 0; i < M; ++i)
      o[r * M + i] = sg[i] > 0 ? src[r * D + p[i]] : -src[r * D + p[i]];
  return y;
}

template <class T>
void detail::bw_gather_cols(Tape<T>& t, const Node<T>& n) {
  // y[r, i] = s_i x[r, p_i]: dx[r, p_i] += s_i dy[r, i]; rows are disjoint.
  T* dx = grad_of(t, n, 0);
  if (!dx) return;
  const int64_t R = n.rows, D = n.cols, M = n.list_len;
  const int32_t* p = t.list(n.list);
  const int32_t* sg = p + M;
#pragma omp parallel for schedule(static) if (R * M >= kParallelElems)
  for (int64_t r = 0; r < R; ++r)
    for (int64_t i = 0; i < M; ++i) {
      const T g = n.grad[r * M + i];
      dx[r * D + p[i]] += sg[i] > 0 ? g : -g;
    }
}

#define SYMFLOW_INSTANTIATE(T)                                                               \
  template Var<T> reshape<T>(Var<T>, Shape);                                                 \
  template Var<T> detach<T>(Var<T>);                                                         \
  template Var<T> transpose<T>(Var<T>);                                                      \
  template Var<T> transpose<T>(Var<T>, int, int);                                            \
  template Var<T> concat<T>(std::span<const Var<T>>, int);                                   \
  template Var<T> concat<T>(std::initializer_list<Var<T>>, int);                             \
  template Var<T> slice<T>(Var<T>, int, int64_t, int64_t);                                   \
  template Var<T> index_select<T>(Var<T>, std::span<const int32_t>);                         \
  template Var<T> gather_cols<T>(Var<T>, std::span<const int32_t>, std::span<const int8_t>); \
  template void detail::bw_transpose<T>(Tape<T>&, const Node<T>&);                           \
  template void detail::bw_concat<T>(Tape<T>&, const Node<T>&);                              \
  template void detail::bw_slice<T>(Tape<T>&, const Node<T>&);                               \
  template void detail::bw_index_select<T>(Tape<T>&, const Node<T>&);                        \
  template void detail::bw_gather_cols<T>(Tape<T>&, const Node<T>&);
SYMFLOW_INSTANTIATE(float)
SYMFLOW_INSTANTIATE(double)
#undef SYMFLOW_INSTANTIATE

}  // namespace symflow::ad
