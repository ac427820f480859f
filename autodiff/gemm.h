// Row-major GEMM used by every matrix product of the tape.
//
// C (M, N) = alpha * op(A) op(B) + beta * C, with op(A) (M, K) and op(B) (K, N); lda, ldb, ldc
// are row strides (elements between consecutive rows of the stored matrix).
//  - float: oneDNN's dnnl_sgemm (JIT-compiled per new shape on first use; threads are
//    OpenMP's). Throws std::runtime_error if oneDNN reports an error.
//  - double: a cache-blocked loop nest in a fixed summation order (used for gradient checks;
//    single-threaded, bitwise independent of the thread count).
#pragma once

#include <cstdint>

namespace symflow::ad {

template <class T>
void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, T alpha, const T* A,
          int64_t lda, const T* B, int64_t ldb, T beta, T* C, int64_t ldc);

}  // namespace symflow::ad
