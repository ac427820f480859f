// Internal: the backward kernels Tape::backward dispatches to, and helpers shared by the op
// files. Not part of the public API.
#pragma once

#include <cstdint>
#include <string>

#include "autodiff/tape.h"

namespace symflow::ad::detail {

// Elementwise loops of at least this many elements run on OpenMP threads; smaller ones stay
// serial (thread start-up costs more than the work).
constexpr int64_t kParallelElems = 1 << 15;
// Row loops (norms, softmax) go parallel above this many elements in total.
constexpr int64_t kParallelRowElems = 1 << 14;

// Node n's input j, or nullptr if unused.
template <class T>
inline Node<T>* input(Tape<T>& t, const Node<T>& n, int j) {
  return n.in[j] >= 0 ? &t.node(n.in[j]) : nullptr;
}
// Gradient of input j, ready for +=, if it requires grad; else nullptr.
template <class T>
inline T* grad_of(Tape<T>& t, const Node<T>& n, int j) {
  return n.in[j] >= 0 ? t.grad_accum(n.in[j]) : nullptr;
}
// Gradient of input j for a GEMM (beta set to 0 on the first contribution); else nullptr.
template <class T>
inline T* grad_gemm_of(Tape<T>& t, const Node<T>& n, int j, T* beta) {
  return n.in[j] >= 0 ? t.grad_gemm(n.in[j], beta) : nullptr;
}

[[noreturn]] void fail(const std::string& who, const std::string& what);

// db[j] += sum_r dz[r * ld + j] for j < cols (a bias gradient). The rows are cut into fixed
// chunks of kColumnSumRows; each chunk sums its rows in order into the tape's scratch, the chunks
// in parallel, then db adds the chunks' sums in chunk order. The result depends on R and cols
// only, not on the thread count, and a bias of few outputs over many rows (64 over the 4864
// token rows of a transformer batch) is shared by the threads, which column blocks were not.
constexpr int64_t kColumnSumRows = 256;
template <class T>
inline void add_column_sums(Tape<T>& t, const T* dz, int64_t ld, int64_t R, int64_t cols, T* db) {
  if (R <= 0 || cols <= 0) return;
  const int64_t chunks = (R + kColumnSumRows - 1) / kColumnSumRows;
  T* part = t.scratch(chunks * cols);
#pragma omp parallel for schedule(static) if (R * cols >= kParallelElems)
  for (int64_t c = 0; c < chunks; ++c) {
    const int64_t r0 = c * kColumnSumRows;
    const int64_t r1 = r0 + kColumnSumRows < R ? r0 + kColumnSumRows : R;
    T* p = part + c * cols;
    const T* first = dz + r0 * ld;
    for (int64_t j = 0; j < cols; ++j) p[j] = first[j];
    for (int64_t r = r0 + 1; r < r1; ++r) {
      const T* dzr = dz + r * ld;
#pragma omp simd
      for (int64_t j = 0; j < cols; ++j) p[j] += dzr[j];
    }
  }
  for (int64_t c = 0; c < chunks; ++c) {
    const T* p = part + c * cols;
#pragma omp simd
    for (int64_t j = 0; j < cols; ++j) db[j] += p[j];
  }
}

// The tape of x after checking that x is a valid Var of the tape's current generation (never
// dereferences a null tape).
template <class T>
inline Tape<T>& tape_of(Var<T> x, const char* who) {
  if (!x.valid()) fail(who, "invalid (default-constructed) Var");
  x.tape->check(x, who);
  return *x.tape;
}

#define SYMFLOW_AD_BACKWARD(name) \
  template <class T>              \
  void name(Tape<T>& t, const Node<T>& n)

SYMFLOW_AD_BACKWARD(bw_matmul);
SYMFLOW_AD_BACKWARD(bw_bmm);
SYMFLOW_AD_BACKWARD(bw_linear);
SYMFLOW_AD_BACKWARD(bw_c2_linear);
SYMFLOW_AD_BACKWARD(bw_binary);     // add, sub, mul, div
SYMFLOW_AD_BACKWARD(bw_broadcast);  // add_row, mul_row, add_col, mul_col
SYMFLOW_AD_BACKWARD(bw_repeat);
SYMFLOW_AD_BACKWARD(bw_unary);   // scale, add_scalar, exp, log, sqrt, square, activation
SYMFLOW_AD_BACKWARD(bw_reduce);  // sum/mean all and along an axis
SYMFLOW_AD_BACKWARD(bw_transpose);
SYMFLOW_AD_BACKWARD(bw_concat);
SYMFLOW_AD_BACKWARD(bw_slice);
SYMFLOW_AD_BACKWARD(bw_index_select);
SYMFLOW_AD_BACKWARD(bw_gather_cols);
SYMFLOW_AD_BACKWARD(bw_softmax);
SYMFLOW_AD_BACKWARD(bw_log_softmax);
SYMFLOW_AD_BACKWARD(bw_rms_norm);
SYMFLOW_AD_BACKWARD(bw_layer_norm);
SYMFLOW_AD_BACKWARD(bw_attention);
SYMFLOW_AD_BACKWARD(bw_c2_attention);
SYMFLOW_AD_BACKWARD(bw_mse);

#undef SYMFLOW_AD_BACKWARD

}  // namespace symflow::ad::detail
