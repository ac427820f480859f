// Row-major GEMM used by every matrix product of the tape.
//
// C (M, N) = alpha * op(A) op(B) + beta * C, with op(A) (M, K) and op(B) (K, N); lda, ldb, ldc
// are row strides (elements between consecutive rows of the stored matrix).
//  - float: oneDNN's dnnl_sgemm (JIT-compiled per new shape on first use). Products of
//    kSerialGemmWork multiply-adds or more use OpenMP's threads. Smaller ones never open an
//    OpenMP region (gemm.cc says why). Those of fewer than kSplitGemmMaxRows rows and at least
//    kSplitGemmMinWork multiply-adds (a batch-1 velocity's layers) are computed as two halves
//    fixed by the shape, each a single-threaded oneDNN call, through run_in_two
//    (helper_thread.h: the second half on the helper thread when it is awake): two row blocks
//    (the first M - M / 2 rows) if M >= kSplitGemmMinRows and N < kSplitGemmRowsBelowCols, else two
//    column blocks if N >= kSplitGemmMinCols (the left one kSplitGemmColAlign-aligned, at least
//    as wide as the right). The rest run whole on the calling thread. So a small product gives
//    the same bits at any thread count, whichever thread ran a half. The caller's thread
//    setting is restored before the call returns. Throws std::runtime_error if oneDNN reports
//    an error (on either thread).
//  - double: a cache-blocked loop nest in a fixed summation order (used for gradient checks;
//    single-threaded, bitwise independent of the thread count).
//
// An epilogue, if given, finishes the block rows [i0, i1) x columns [j0, j1) of C after it is
// computed, on the thread that computed it: once with (0, M, 0, N, may_fork = true) for a
// product run whole, or once per half with may_fork = false, where it must not open an OpenMP
// region (the other half may be running on the other core). ad::linear's bias and activation
// run this way.
#pragma once

#include <cstdint>
#include <vector>

namespace symflow::ad {

inline constexpr int64_t kSerialGemmWork = int64_t(1) << 21;    // M * N * K
inline constexpr int64_t kSplitGemmMinWork = int64_t(1) << 16;  // M * N * K
inline constexpr int64_t kSplitGemmMinCols = 32;
inline constexpr int64_t kSplitGemmMinRows = 16;
inline constexpr int64_t kSplitGemmMaxRows = 32;
inline constexpr int64_t kSplitGemmRowsBelowCols = 256;
inline constexpr int64_t kSplitGemmColAlign = 16;

// A non-owning reference to a callable void(int64_t i0, int64_t i1, int64_t j0, int64_t j1,
// bool may_fork).
class GemmEpilogue {
 public:
  GemmEpilogue() = default;
  template <class F>
  explicit GemmEpilogue(const F& f)
      : obj_(&f),
        call_([](const void* o, int64_t i0, int64_t i1, int64_t j0, int64_t j1, bool may_fork) {
          (*static_cast<const F*>(o))(i0, i1, j0, j1, may_fork);
        }) {}
  explicit operator bool() const { return call_ != nullptr; }
  void operator()(int64_t i0, int64_t i1, int64_t j0, int64_t j1, bool may_fork) const {
    call_(obj_, i0, i1, j0, j1, may_fork);
  }

 private:
  const void* obj_ = nullptr;
  void (*call_)(const void*, int64_t, int64_t, int64_t, int64_t, bool) = nullptr;
};

template <class T>
void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, T alpha, const T* A,
          int64_t lda, const T* B, int64_t ldb, T beta, T* C, int64_t ldc,
          GemmEpilogue epilogue = {});

// The arguments of one gemm<float> call but its pointers and scalars: what a profiler needs to
// replay the call on buffers of its own (bench/gemm_replay.h).
struct GemmShape {
  bool trans_a = false, trans_b = false;
  int64_t M = 0, N = 0, K = 0, lda = 0, ldb = 0, ldc = 0;
  bool accumulate = false;   // beta != 0
  bool in_parallel = false;  // called from inside an OpenMP parallel region
  double flops() const { return 2.0 * double(M) * double(N) * double(K); }
};

// Profiling only. While `rec` is set, every gemm<float> call (from any thread, under a lock)
// appends its shape to *rec; nullptr stops it, and once that call returns nothing more is
// appended. With no recorder a call pays one relaxed atomic load. The caller owns *rec.
void set_gemm_recorder(std::vector<GemmShape>* rec);

}  // namespace symflow::ad
