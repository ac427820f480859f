// Row-major GEMM used by every matrix product of the tape.
//
// C (M, N) = alpha * op(A) op(B) + beta * C, with op(A) (M, K) and op(B) (K, N); lda, ldb, ldc
// are row strides (elements between consecutive rows of the stored matrix).
//  - float: oneDNN's dnnl_sgemm (JIT-compiled per new shape on first use; threads are
//    OpenMP's). Products of at least kSerialGemmMinRows rows and fewer than kSerialGemmWork
//    multiply-adds run on the calling thread alone (gemm.cc says why); the thread setting is
//    restored before the call returns. Throws std::runtime_error if oneDNN reports an error.
//  - double: a cache-blocked loop nest in a fixed summation order (used for gradient checks;
//    single-threaded, bitwise independent of the thread count).
#pragma once

#include <cstdint>
#include <vector>

namespace symflow::ad {

inline constexpr int64_t kSerialGemmMinRows = 8;
inline constexpr int64_t kSerialGemmWork = int64_t(1) << 21;  // M * N * K

template <class T>
void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, T alpha, const T* A,
          int64_t lda, const T* B, int64_t ldb, T beta, T* C, int64_t ldc);

// The arguments of one gemm<float> call but its pointers and scalars: what a profiler needs to
// replay the call on buffers of its own (bench/gemm_replay.h).
struct GemmShape {
  bool trans_a = false, trans_b = false;
  int64_t M = 0, N = 0, K = 0, lda = 0, ldb = 0, ldc = 0;
  bool accumulate = false;  // beta != 0
  bool in_parallel = false;  // called from inside an OpenMP parallel region
  double flops() const { return 2.0 * double(M) * double(N) * double(K); }
};

// Profiling only. While `rec` is set, every gemm<float> call (from any thread, under a lock)
// appends its shape to *rec; nullptr stops it, and once that call returns nothing more is
// appended. With no recorder a call pays one relaxed atomic load. The caller owns *rec.
void set_gemm_recorder(std::vector<GemmShape>* rec);

}  // namespace symflow::ad
