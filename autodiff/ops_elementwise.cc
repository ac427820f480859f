// Elementwise ops, explicit broadcasts, reductions and the losses.
#include <cmath>
#include <cstring>
#include <string>

#include "autodiff/act_math.h"
#include "autodiff/kernels.h"
#include "autodiff/ops.h"

namespace symflow::ad {

using detail::fail;
using detail::grad_of;
using detail::input;
using detail::kParallelElems;

namespace {

template <class T>
Tape<T>& same_tape(Var<T> a, Var<T> b, const char* who) {
  if (!a.valid() || !b.valid()) fail(who, "invalid (default-constructed) Var");
  if (a.tape != b.tape) fail(who, "operands from different tapes");
  a.tape->check(a, who);
  a.tape->check(b, who);
  return *a.tape;
}

template <class T>
void same_shape(Var<T> a, Var<T> b, const char* who) {
  if (a.shape() != b.shape())
    fail(who, "shapes differ: " + a.shape().str() + " vs " + b.shape().str() +
                  " (no implicit broadcasting; use add_row/add_col/repeat)");
}

// Sum of n values in a fixed order independent of the thread count: 8 interleaved double
// accumulators (vectorisable), combined in a fixed tree.
template <class T, class F>
double fixed_sum(int64_t n, F&& f) {
  double acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  int64_t i = 0;
  for (; i + 8 <= n; i += 8)
    for (int k = 0; k < 8; ++k) acc[k] += static_cast<double>(f(i + k));
  for (int k = 0; i < n; ++i, ++k) acc[k] += static_cast<double>(f(i));
  return ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
}

}  // namespace

// ---- add, sub, mul, div: in = {a, b}, same shape ------------------------------------------

template <class T>
static Var<T> binary(Var<T> a, Var<T> b, Op op, const char* who) {
  Tape<T>& t = same_tape(a, b, who);
  same_shape(a, b, who);
  Var<T> y = t.record(op, a.shape(), {a, b}, who);
  const int64_t N = a.numel();
  const T* x0 = a.value();
  const T* x1 = b.value();
  T* o = t.node(y.id).out;
  switch (op) {
    case Op::kAdd:
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
      for (int64_t e = 0; e < N; ++e) o[e] = x0[e] + x1[e];
      break;
    case Op::kSub:
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
      for (int64_t e = 0; e < N; ++e) o[e] = x0[e] - x1[e];
      break;
    case Op::kMul:
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
      for (int64_t e = 0; e < N; ++e) o[e] = x0[e] * x1[e];
      break;
    default:
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
      for (int64_t e = 0; e < N; ++e) o[e] = x0[e] / x1[e];
      break;
  }
  return y;
}

template <class T>
Var<T> add(Var<T> a, Var<T> b) {
  return binary(a, b, Op::kAdd, "add");
}
template <class T>
Var<T> sub(Var<T> a, Var<T> b) {
  return binary(a, b, Op::kSub, "sub");
}
template <class T>
Var<T> mul(Var<T> a, Var<T> b) {
  return binary(a, b, Op::kMul, "mul");
}
template <class T>
Var<T> div(Var<T> a, Var<T> b) {
  return binary(a, b, Op::kDiv, "div");
}

template <class T>
void detail::bw_binary(Tape<T>& t, const Node<T>& n) {
  const int64_t N = n.shape.numel();
  const T* dy = n.grad;
  const T* a = input(t, n, 0)->value;
  const T* b = input(t, n, 1)->value;
  if (n.op == Op::kAdd || n.op == Op::kSub) {
    // dx = +-dy: written outright when this is the first contribution to dx (no zeroing pass
    // before; the residual connections of a transformer), else added.
    for (int j = 0; j < 2; ++j) {
      T beta = 1;
      T* dx = detail::grad_gemm_of(t, n, j, &beta);
      if (!dx) continue;
      const T sg = (j == 1 && n.op == Op::kSub) ? T(-1) : T(1);
      if (beta == T(0)) {  // dx is not initialised: no beta * dx (0 * NaN)
#pragma omp parallel for simd schedule(static) if (N >= kParallelElems)
        for (int64_t e = 0; e < N; ++e) dx[e] = sg * dy[e];
      } else {
#pragma omp parallel for simd schedule(static) if (N >= kParallelElems)
        for (int64_t e = 0; e < N; ++e) dx[e] += sg * dy[e];
      }
    }
    return;
  }
  T* da = grad_of(t, n, 0);
  T* db = grad_of(t, n, 1);
  switch (n.op) {
    case Op::kMul:  // y = a * b
      if (da)
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
        for (int64_t e = 0; e < N; ++e) da[e] += dy[e] * b[e];
      if (db)
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
        for (int64_t e = 0; e < N; ++e) db[e] += dy[e] * a[e];
      break;
    default:  // y = a / b: da = dy / b, db = -dy a / b^2 = -dy y / b
      if (da)
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
        for (int64_t e = 0; e < N; ++e) da[e] += dy[e] / b[e];
      if (db)
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
        for (int64_t e = 0; e < N; ++e) db[e] -= dy[e] * n.value[e] / b[e];
      break;
  }
}

// ---- add_row, mul_row (b over the last axis), add_col, mul_col (b per row) -------------------
// Payload: in = {a, b}; rows = R, cols = D (last axis).

template <class T>
static Var<T> broadcast(Var<T> a, Var<T> b, Op op, const char* who) {
  Tape<T>& t = same_tape(a, b, who);
  const Shape& sa = a.shape();
  if (sa.rank < 1) fail(who, "a must have rank >= 1, got " + sa.str());
  const int64_t D = sa[sa.rank - 1];
  const int64_t R = D ? sa.numel() / D : 0;
  const bool row = op == Op::kAddRow || op == Op::kMulRow;
  if (row) {
    if (b.shape().rank != 1 || b.shape()[0] != D)
      fail(who,
           "b must be (" + std::to_string(D) + ") for a " + sa.str() + ", got " + b.shape().str());
  } else if (b.numel() != R) {
    fail(who, "b must have " + std::to_string(R) + " elements (one per row of a " + sa.str() +
                  "), got " + b.shape().str());
  }
  Var<T> y = t.record(op, sa, {a, b}, who);
  Node<T>& n = t.node(y.id);
  n.rows = R;
  n.cols = D;
  const T* x = a.value();
  const T* v = b.value();
  T* o = n.out;
  const bool mulop = op == Op::kMulRow || op == Op::kMulCol;
#pragma omp parallel for schedule(static) if (R * D >= kParallelElems)
  for (int64_t r = 0; r < R; ++r) {
    const T* xr = x + r * D;
    T* orow = o + r * D;
    if (row) {
      if (mulop)
        for (int64_t j = 0; j < D; ++j) orow[j] = xr[j] * v[j];
      else
        for (int64_t j = 0; j < D; ++j) orow[j] = xr[j] + v[j];
    } else {
      const T c = v[r];
      if (mulop)
        for (int64_t j = 0; j < D; ++j) orow[j] = xr[j] * c;
      else
        for (int64_t j = 0; j < D; ++j) orow[j] = xr[j] + c;
    }
  }
  return y;
}

template <class T>
Var<T> add_row(Var<T> a, Var<T> b) {
  return broadcast(a, b, Op::kAddRow, "add_row");
}
template <class T>
Var<T> mul_row(Var<T> a, Var<T> b) {
  return broadcast(a, b, Op::kMulRow, "mul_row");
}
template <class T>
Var<T> add_col(Var<T> a, Var<T> b) {
  return broadcast(a, b, Op::kAddCol, "add_col");
}
template <class T>
Var<T> mul_col(Var<T> a, Var<T> b) {
  return broadcast(a, b, Op::kMulCol, "mul_col");
}

template <class T>
void detail::bw_broadcast(Tape<T>& t, const Node<T>& n) {
  const int64_t R = n.rows, D = n.cols;
  const T* dy = n.grad;
  const T* a = input(t, n, 0)->value;
  const T* b = input(t, n, 1)->value;
  T* da = grad_of(t, n, 0);
  T* db = grad_of(t, n, 1);
  switch (n.op) {
    case Op::kAddRow:  // y[r, j] = a[r, j] + b[j]
      if (da)
        for (int64_t e = 0; e < R * D; ++e) da[e] += dy[e];
      if (db)
        for (int64_t r = 0; r < R; ++r)
          for (int64_t j = 0; j < D; ++j) db[j] += dy[r * D + j];
      break;
    case Op::kMulRow:  // y[r, j] = a[r, j] * b[j]
      if (da)
#pragma omp parallel for schedule(static) if (R * D >= kParallelElems)
        for (int64_t r = 0; r < R; ++r)
          for (int64_t j = 0; j < D; ++j) da[r * D + j] += dy[r * D + j] * b[j];
      if (db)
        for (int64_t r = 0; r < R; ++r)
          for (int64_t j = 0; j < D; ++j) db[j] += dy[r * D + j] * a[r * D + j];
      break;
    case Op::kAddCol:  // y[r, j] = a[r, j] + b[r]
      if (da)
        for (int64_t e = 0; e < R * D; ++e) da[e] += dy[e];
      if (db)
#pragma omp parallel for schedule(static) if (R * D >= kParallelElems)
        for (int64_t r = 0; r < R; ++r) {
          T s = 0;
#pragma omp simd reduction(+ : s)
          for (int64_t j = 0; j < D; ++j) s += dy[r * D + j];
          db[r] += s;
        }
      break;
    default:  // kMulCol: y[r, j] = a[r, j] * b[r]
      if (da)
#pragma omp parallel for schedule(static) if (R * D >= kParallelElems)
        for (int64_t r = 0; r < R; ++r)
          for (int64_t j = 0; j < D; ++j) da[r * D + j] += dy[r * D + j] * b[r];
      if (db)
#pragma omp parallel for schedule(static) if (R * D >= kParallelElems)
        for (int64_t r = 0; r < R; ++r) {
          T s = 0;
#pragma omp simd reduction(+ : s)
          for (int64_t j = 0; j < D; ++j) s += dy[r * D + j] * a[r * D + j];
          db[r] += s;
        }
      break;
  }
}

// ---- repeat: insert an axis of size n. Payload: in = {x}; outer, mid = n, inner.

template <class T>
Var<T> repeat(Var<T> x, int axis, int64_t count) {
  Tape<T>& t = detail::tape_of(x, "repeat");
  const Shape& s = x.shape();
  if (axis < 0 || axis > s.rank || s.rank >= kMaxRank)
    fail("repeat", "axis " + std::to_string(axis) + " invalid for shape " + s.str());
  if (count < 0) fail("repeat", "negative count " + std::to_string(count));
  Shape so;
  so.rank = s.rank + 1;
  int64_t outer = 1, inner = 1;
  for (int d = 0; d < so.rank; ++d) {
    if (d < axis) {
      so.dim[d] = s.dim[d];
      outer *= s.dim[d];
    } else if (d == axis) {
      so.dim[d] = count;
    } else {
      so.dim[d] = s.dim[d - 1];
      inner *= s.dim[d - 1];
    }
  }
  Var<T> y = t.record(Op::kRepeat, so, {x}, "repeat");
  Node<T>& n = t.node(y.id);
  n.outer = outer;
  n.mid = count;
  n.inner = inner;
  const T* xv = x.value();
  for (int64_t o = 0; o < outer; ++o)
    for (int64_t c = 0; c < count; ++c)
      std::memcpy(n.out + (o * count + c) * inner, xv + o * inner, sizeof(T) * inner);
  return y;
}

template <class T>
void detail::bw_repeat(Tape<T>& t, const Node<T>& n) {
  // y[o, c, i] = x[o, i]: dx[o, i] += sum_c dy[o, c, i].
  T* dx = grad_of(t, n, 0);
  if (!dx) return;
  const int64_t outer = n.outer, count = n.mid, inner = n.inner;
  for (int64_t o = 0; o < outer; ++o)
    for (int64_t c = 0; c < count; ++c) {
      const T* g = n.grad + (o * count + c) * inner;
      T* d = dx + o * inner;
      for (int64_t i = 0; i < inner; ++i) d[i] += g[i];
    }
}

// ---- unary: in = {x}; scalar = c (scale, add_scalar); act (kAct) --------------------------------

template <class T>
static Var<T> unary(Var<T> x, Op op, double c, Act act, const char* who) {
  Tape<T>& t = detail::tape_of(x, who);
  Var<T> y = t.record(op, x.shape(), {x}, who);
  Node<T>& n = t.node(y.id);
  n.scalar = c;
  n.act = act;
  const int64_t N = x.numel();
  const T* a = x.value();
  T* o = n.out;
  const T cc = static_cast<T>(c);
  switch (op) {
    case Op::kScale:
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
      for (int64_t e = 0; e < N; ++e) o[e] = cc * a[e];
      break;
    case Op::kAddScalar:
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
      for (int64_t e = 0; e < N; ++e) o[e] = a[e] + cc;
      break;
    case Op::kExp:
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
      for (int64_t e = 0; e < N; ++e) o[e] = detail::exp_of(a[e]);
      break;
    case Op::kLog:
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
      for (int64_t e = 0; e < N; ++e) o[e] = std::log(a[e]);
      break;
    case Op::kSqrt:
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
      for (int64_t e = 0; e < N; ++e) o[e] = std::sqrt(a[e]);
      break;
    case Op::kSquare:
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
      for (int64_t e = 0; e < N; ++e) o[e] = a[e] * a[e];
      break;
    default:  // kAct
      detail::dispatch_act(act, [&](auto tag) {
        constexpr Act A = decltype(tag)::value;
#pragma omp parallel for schedule(static) if (N >= kParallelElems / 4)
        for (int64_t e = 0; e < N; ++e) o[e] = detail::act_forward<A>(a[e]);
      });
      break;
  }
  return y;
}

template <class T>
Var<T> scale(Var<T> x, double c) {
  return unary(x, Op::kScale, c, Act::kNone, "scale");
}
template <class T>
Var<T> add_scalar(Var<T> x, double c) {
  return unary(x, Op::kAddScalar, c, Act::kNone, "add_scalar");
}
template <class T>
Var<T> exp(Var<T> x) {
  return unary(x, Op::kExp, 0, Act::kNone, "exp");
}
template <class T>
Var<T> log(Var<T> x) {
  return unary(x, Op::kLog, 0, Act::kNone, "log");
}
template <class T>
Var<T> sqrt(Var<T> x) {
  return unary(x, Op::kSqrt, 0, Act::kNone, "sqrt");
}
template <class T>
Var<T> square(Var<T> x) {
  return unary(x, Op::kSquare, 0, Act::kNone, "square");
}
template <class T>
Var<T> activation(Var<T> x, Act act) {
  return unary(x, Op::kAct, 0, act, "activation");
}
template <class T>
Var<T> tanh(Var<T> x) {
  return activation(x, Act::kTanh);
}
template <class T>
Var<T> sigmoid(Var<T> x) {
  return activation(x, Act::kSigmoid);
}
template <class T>
Var<T> relu(Var<T> x) {
  return activation(x, Act::kReLU);
}
template <class T>
Var<T> silu(Var<T> x) {
  return activation(x, Act::kSiLU);
}
template <class T>
Var<T> gelu(Var<T> x) {
  return activation(x, Act::kGELU);
}
template <class T>
Var<T> gelu_erf(Var<T> x) {
  return activation(x, Act::kGELUErf);
}
template <class T>
Var<T> mish(Var<T> x) {
  return activation(x, Act::kMish);
}

template <class T>
void detail::bw_unary(Tape<T>& t, const Node<T>& n) {
  T* dx = grad_of(t, n, 0);
  if (!dx) return;
  const int64_t N = n.shape.numel();
  const T* dy = n.grad;
  const T* x = input(t, n, 0)->value;
  const T* y = n.value;
  const T c = static_cast<T>(n.scalar);
  switch (n.op) {
    case Op::kScale:  // y = c x
      for (int64_t e = 0; e < N; ++e) dx[e] += c * dy[e];
      break;
    case Op::kAddScalar:  // y = x + c
      for (int64_t e = 0; e < N; ++e) dx[e] += dy[e];
      break;
    case Op::kExp:  // y = exp(x)
      for (int64_t e = 0; e < N; ++e) dx[e] += dy[e] * y[e];
      break;
    case Op::kLog:  // y = log(x)
      for (int64_t e = 0; e < N; ++e) dx[e] += dy[e] / x[e];
      break;
    case Op::kSqrt:  // y = sqrt(x): dx = dy / (2 y)
      for (int64_t e = 0; e < N; ++e) dx[e] += dy[e] / (T(2) * y[e]);
      break;
    case Op::kSquare:  // y = x^2
      for (int64_t e = 0; e < N; ++e) dx[e] += T(2) * x[e] * dy[e];
      break;
    default:  // y = act(x)
      dispatch_act(n.act, [&](auto tag) {
        constexpr Act A = decltype(tag)::value;
#pragma omp parallel for schedule(static) if (N >= kParallelElems / 4)
        for (int64_t e = 0; e < N; ++e) dx[e] += dy[e] * act_derivative<A>(x[e], y[e]);
      });
      break;
  }
}

// ---- reductions. kSumAll/kMeanAll: in = {x}. kSumAxis/kMeanAxis: i[0] = outer, i[1] = n,
// i[2] = inner (x seen as (outer, n, inner)).

template <class T>
static Var<T> reduce_all(Var<T> x, bool is_mean, const char* who) {
  Tape<T>& t = detail::tape_of(x, who);
  Var<T> y = t.record(is_mean ? Op::kMeanAll : Op::kSumAll, Shape{}, {x}, who);
  const int64_t N = x.numel();
  const T* a = x.value();
  double s = fixed_sum<T>(N, [&](int64_t e) { return a[e]; });
  if (is_mean) s /= static_cast<double>(std::max<int64_t>(N, 1));
  t.node(y.id).out[0] = static_cast<T>(s);
  return y;
}

template <class T>
Var<T> sum(Var<T> x) {
  return reduce_all(x, false, "sum");
}
template <class T>
Var<T> mean(Var<T> x) {
  return reduce_all(x, true, "mean");
}

template <class T>
static Var<T> reduce_axis(Var<T> x, int axis, bool is_mean, const char* who) {
  Tape<T>& t = detail::tape_of(x, who);
  const Shape& s = x.shape();
  if (axis < 0 || axis >= s.rank)
    fail(who, "axis " + std::to_string(axis) + " out of range for shape " + s.str());
  Shape so;
  so.rank = s.rank - 1;
  int64_t outer = 1, inner = 1;
  for (int d = 0, k = 0; d < s.rank; ++d) {
    if (d == axis) continue;
    so.dim[k++] = s.dim[d];
    if (d < axis)
      outer *= s.dim[d];
    else
      inner *= s.dim[d];
  }
  const int64_t cnt = s.dim[axis];
  Var<T> y = t.record(is_mean ? Op::kMeanAxis : Op::kSumAxis, so, {x}, who);
  Node<T>& n = t.node(y.id);
  n.outer = outer;
  n.mid = cnt;
  n.inner = inner;
  const T* a = x.value();
  T* o = n.out;
  const T f = is_mean ? T(1) / static_cast<T>(std::max<int64_t>(cnt, 1)) : T(1);
#pragma omp parallel for schedule(static) if (outer * cnt * inner >= kParallelElems)
  for (int64_t p = 0; p < outer; ++p) {
    T* op = o + p * inner;
    for (int64_t i = 0; i < inner; ++i) op[i] = T(0);
    for (int64_t c = 0; c < cnt; ++c) {
      const T* ap = a + (p * cnt + c) * inner;
      for (int64_t i = 0; i < inner; ++i) op[i] += ap[i];
    }
    for (int64_t i = 0; i < inner; ++i) op[i] *= f;
  }
  return y;
}

template <class T>
Var<T> sum(Var<T> x, int axis) {
  return reduce_axis(x, axis, false, "sum(axis)");
}
template <class T>
Var<T> mean(Var<T> x, int axis) {
  return reduce_axis(x, axis, true, "mean(axis)");
}

template <class T>
void detail::bw_reduce(Tape<T>& t, const Node<T>& n) {
  T* dx = grad_of(t, n, 0);
  if (!dx) return;
  const Node<T>& x = *input(t, n, 0);
  if (n.op == Op::kSumAll || n.op == Op::kMeanAll) {
    // y = sum_e x[e] (/ N)
    const int64_t N = x.shape.numel();
    const T g =
        n.op == Op::kMeanAll ? n.grad[0] / static_cast<T>(std::max<int64_t>(N, 1)) : n.grad[0];
    for (int64_t e = 0; e < N; ++e) dx[e] += g;
    return;
  }
  // y[p, i] = sum_c x[p, c, i] (/ cnt)
  const int64_t outer = n.outer, cnt = n.mid, inner = n.inner;
  const T f = n.op == Op::kMeanAxis ? T(1) / static_cast<T>(std::max<int64_t>(cnt, 1)) : T(1);
  for (int64_t p = 0; p < outer; ++p)
    for (int64_t c = 0; c < cnt; ++c) {
      T* d = dx + (p * cnt + c) * inner;
      const T* g = n.grad + p * inner;
      for (int64_t i = 0; i < inner; ++i) d[i] += f * g[i];
    }
}

// ---- mse, weighted_mse: in = {a, b} or {a, b, w} -> scalar ----------------------------------

template <class T>
Var<T> mse(Var<T> a, Var<T> b) {
  Tape<T>& t = same_tape(a, b, "mse");
  same_shape(a, b, "mse");
  Var<T> y = t.record(Op::kMSE, Shape{}, {a, b}, "mse");
  const int64_t N = a.numel();
  const T* x0 = a.value();
  const T* x1 = b.value();
  const double s = fixed_sum<T>(N, [&](int64_t e) {
    const double d = static_cast<double>(x0[e]) - static_cast<double>(x1[e]);
    return d * d;
  });
  t.node(y.id).out[0] = static_cast<T>(s / static_cast<double>(std::max<int64_t>(N, 1)));
  return y;
}

template <class T>
Var<T> weighted_mse(Var<T> a, Var<T> b, Var<T> w) {
  Tape<T>& t = same_tape(a, b, "weighted_mse");
  same_tape(a, w, "weighted_mse");
  same_shape(a, b, "weighted_mse");
  same_shape(a, w, "weighted_mse");
  Var<T> y = t.record(Op::kWeightedMSE, Shape{}, {a, b, w}, "weighted_mse");
  const int64_t N = a.numel();
  const T* x0 = a.value();
  const T* x1 = b.value();
  const T* wv = w.value();
  const double s = fixed_sum<T>(N, [&](int64_t e) {
    const double d = static_cast<double>(x0[e]) - static_cast<double>(x1[e]);
    return static_cast<double>(wv[e]) * d * d;
  });
  t.node(y.id).out[0] = static_cast<T>(s / static_cast<double>(std::max<int64_t>(N, 1)));
  return y;
}

template <class T>
void detail::bw_mse(Tape<T>& t, const Node<T>& n) {
  // y = sum_e w[e] (a[e] - b[e])^2 / N (w = 1 for mse):
  // da = 2 w (a - b) / N dy, db = -da, dw = (a - b)^2 / N dy.
  const Node<T>& A = *input(t, n, 0);
  const int64_t N = A.shape.numel();
  const T* a = A.value;
  const T* b = input(t, n, 1)->value;
  const T* w = n.op == Op::kWeightedMSE ? input(t, n, 2)->value : nullptr;
  T* da = grad_of(t, n, 0);
  T* db = grad_of(t, n, 1);
  T* dw = w ? grad_of(t, n, 2) : nullptr;
  const T g = n.grad[0] / static_cast<T>(std::max<int64_t>(N, 1));
#pragma omp parallel for schedule(static) if (N >= kParallelElems)
  for (int64_t e = 0; e < N; ++e) {
    const T d = a[e] - b[e];
    const T ge = T(2) * g * d * (w ? w[e] : T(1));
    if (da) da[e] += ge;
    if (db) db[e] -= ge;
    if (dw) dw[e] += g * d * d;
  }
}

#define SYMFLOW_INSTANTIATE(T)                                     \
  template Var<T> add<T>(Var<T>, Var<T>);                          \
  template Var<T> sub<T>(Var<T>, Var<T>);                          \
  template Var<T> mul<T>(Var<T>, Var<T>);                          \
  template Var<T> div<T>(Var<T>, Var<T>);                          \
  template Var<T> add_row<T>(Var<T>, Var<T>);                      \
  template Var<T> mul_row<T>(Var<T>, Var<T>);                      \
  template Var<T> add_col<T>(Var<T>, Var<T>);                      \
  template Var<T> mul_col<T>(Var<T>, Var<T>);                      \
  template Var<T> repeat<T>(Var<T>, int, int64_t);                 \
  template Var<T> scale<T>(Var<T>, double);                        \
  template Var<T> add_scalar<T>(Var<T>, double);                   \
  template Var<T> exp<T>(Var<T>);                                  \
  template Var<T> log<T>(Var<T>);                                  \
  template Var<T> sqrt<T>(Var<T>);                                 \
  template Var<T> square<T>(Var<T>);                               \
  template Var<T> activation<T>(Var<T>, Act);                      \
  template Var<T> tanh<T>(Var<T>);                                 \
  template Var<T> sigmoid<T>(Var<T>);                              \
  template Var<T> relu<T>(Var<T>);                                 \
  template Var<T> silu<T>(Var<T>);                                 \
  template Var<T> gelu<T>(Var<T>);                                 \
  template Var<T> gelu_erf<T>(Var<T>);                             \
  template Var<T> mish<T>(Var<T>);                                 \
  template Var<T> sum<T>(Var<T>);                                  \
  template Var<T> mean<T>(Var<T>);                                 \
  template Var<T> sum<T>(Var<T>, int);                             \
  template Var<T> mean<T>(Var<T>, int);                            \
  template Var<T> mse<T>(Var<T>, Var<T>);                          \
  template Var<T> weighted_mse<T>(Var<T>, Var<T>, Var<T>);         \
  template void detail::bw_binary<T>(Tape<T>&, const Node<T>&);    \
  template void detail::bw_broadcast<T>(Tape<T>&, const Node<T>&); \
  template void detail::bw_repeat<T>(Tape<T>&, const Node<T>&);    \
  template void detail::bw_unary<T>(Tape<T>&, const Node<T>&);     \
  template void detail::bw_reduce<T>(Tape<T>&, const Node<T>&);    \
  template void detail::bw_mse<T>(Tape<T>&, const Node<T>&);
SYMFLOW_INSTANTIATE(float)
SYMFLOW_INSTANTIATE(double)
#undef SYMFLOW_INSTANTIATE

}  // namespace symflow::ad
