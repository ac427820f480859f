// Counts every heap allocation of the test binary that includes this header (exactly one
// translation unit of a binary may include it): glibc's malloc family (which std::aligned_alloc
// and the GEMM library end in) and operator new are replaced by counting wrappers around glibc's
// __libc_* entry points, and each allocation is attributed to the shared object that called the
// allocator, so the OpenMP runtime (libgomp) and the GEMM library (oneDNN) are counted apart
// from everything else. Not for sanitizer builds (the wrappers take the sanitizer's place).
#pragma once

#include <link.h>

#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <new>
#include <utility>
#include <vector>

extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
void __libc_free(void*);
}

namespace {

std::atomic<long> g_allocs{0};          // every allocation
std::atomic<long> g_runtime_allocs{0};  // called directly from libgomp or libdnnl

// Address ranges of libgomp's and libdnnl's loaded segments (filled once, before counting).
struct Range {
  uintptr_t lo, hi;
};
Range g_ranges[16];
int g_num_ranges = 0;

int collect_ranges(dl_phdr_info* info, size_t, void*) {
  const char* name = info->dlpi_name ? info->dlpi_name : "";
  if (!std::strstr(name, "libgomp") && !std::strstr(name, "libdnnl")) return 0;
  for (int i = 0; i < info->dlpi_phnum && g_num_ranges < 16; ++i)
    if (info->dlpi_phdr[i].p_type == PT_LOAD) {
      const uintptr_t lo = info->dlpi_addr + info->dlpi_phdr[i].p_vaddr;
      g_ranges[g_num_ranges++] = {lo, lo + info->dlpi_phdr[i].p_memsz};
    }
  return 0;
}

inline void count(void* caller) {
  g_allocs.fetch_add(1, std::memory_order_relaxed);
  const auto a = reinterpret_cast<uintptr_t>(caller);
  for (int i = 0; i < g_num_ranges; ++i)
    if (a >= g_ranges[i].lo && a < g_ranges[i].hi) {
      g_runtime_allocs.fetch_add(1, std::memory_order_relaxed);
      return;
    }
}

}  // namespace

extern "C" {
void* malloc(size_t n) {
  count(__builtin_return_address(0));
  return __libc_malloc(n);
}
void* calloc(size_t a, size_t b) {
  count(__builtin_return_address(0));
  return __libc_calloc(a, b);
}
void* realloc(void* p, size_t n) {
  count(__builtin_return_address(0));
  return __libc_realloc(p, n);
}
void* aligned_alloc(size_t a, size_t n) {
  count(__builtin_return_address(0));
  return __libc_memalign(a, n);
}
void* memalign(size_t a, size_t n) {
  count(__builtin_return_address(0));
  return __libc_memalign(a, n);
}
int posix_memalign(void** out, size_t a, size_t n) {
  count(__builtin_return_address(0));
  void* p = __libc_memalign(a, n);
  if (!p) return ENOMEM;
  *out = p;
  return 0;
}
void free(void* p) { __libc_free(p); }
}

// operator new is replaced too, so that an allocation made with `new` is attributed to the code
// that called `new` and not to libstdc++ (whose operator new calls malloc): oneDNN's sgemm
// allocates a 192-byte object with `new` on some CPUs' code paths (seen on an AMD EPYC), which
// the malloc wrapper alone counted as symflow's own.
namespace {
void* counted_new(std::size_t n, void* caller) {
  count(caller);
  if (void* p = __libc_malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* counted_new_aligned(std::size_t n, std::align_val_t a, void* caller) {
  count(caller);
  if (void* p = __libc_memalign(static_cast<std::size_t>(a), n ? n : 1)) return p;
  throw std::bad_alloc();
}
}  // namespace
void* operator new(std::size_t n) { return counted_new(n, __builtin_return_address(0)); }
void* operator new[](std::size_t n) { return counted_new(n, __builtin_return_address(0)); }
void* operator new(std::size_t n, std::align_val_t a) {
  return counted_new_aligned(n, a, __builtin_return_address(0));
}
void* operator new[](std::size_t n, std::align_val_t a) {
  return counted_new_aligned(n, a, __builtin_return_address(0));
}
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  count(__builtin_return_address(0));
  return __libc_malloc(n ? n : 1);
}
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept {
  count(__builtin_return_address(0));
  return __libc_malloc(n ? n : 1);
}
void operator delete(void* p) noexcept { __libc_free(p); }
void operator delete[](void* p) noexcept { __libc_free(p); }
void operator delete(void* p, std::size_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::size_t) noexcept { __libc_free(p); }
void operator delete(void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { __libc_free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { __libc_free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { __libc_free(p); }

// Allocations during f(): {all, from code other than libgomp/libdnnl}.
template <class F>
std::pair<long, long> allocations_during(F&& f) {
  if (g_num_ranges == 0) dl_iterate_phdr(collect_ranges, nullptr);
  const long a0 = g_allocs.load(), r0 = g_runtime_allocs.load();
  f();
  const long all = g_allocs.load() - a0, runtime = g_runtime_allocs.load() - r0;
  return {all, all - runtime};
}

// A probe of the counter itself, for each binary that includes this header: a malloc/free and a
// new/delete made by the caller's code. Returns allocations_during's {all, own}: every one of
// them must be seen (all >= 2; the compiler may elide one new/delete pair) and counted as the
// caller's own (own == all).
inline std::pair<long, long> probe_allocations() {
  return allocations_during([] {
    void* volatile p = std::malloc(64);
    std::free(p);
    auto* q = new std::vector<int>(100);
    delete q;
  });
}
