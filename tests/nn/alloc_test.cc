// A training step (batch prep, forward, loss, backward, clipping, AdamW, EMA) allocates nothing
// after the first steps. This binary replaces the C allocation functions (glibc's malloc family,
// which std::aligned_alloc and the GEMM library end in) and operator new with counting wrappers
// around glibc's __libc_* entry points, so every heap allocation in the step is seen, and each is
// attributed to the shared object that called the allocator: the OpenMP runtime (libgomp) and the
// GEMM library (oneDNN) are counted apart from everything else.
#include <gtest/gtest.h>
#include <link.h>

#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <new>

#include "nn/init.h"
#include "nn/layers.h"
#include "nn/optim.h"
#include "nn/transformer.h"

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

namespace symflow::nn {
namespace {

using ad::Param;
using ad::Tape;
using ad::Var;

// One flow-matching step on a fixed batch: a_k = (1-k) a0 + k a1, target a1 - a0.
template <class Net>
struct Step {
  Net& net;
  ParamList<float> params;
  AdamW<float> opt;
  EMA<float> ema;
  Tape<float> tape;
  int64_t B, D;
  ad::Tensor<float> a1, a0, k, ak, target;
  Rng rng{0};
  Step(Net& n, int64_t batch, int64_t dim)
      : net(n),
        params(n.parameters()),
        opt(params, {.lr = 1e-4}),
        ema(params),
        B(batch),
        D(dim),
        a1({batch, dim}),
        a0({batch, dim}),
        k({batch, 1}),
        ak({batch, dim}),
        target({batch, dim}) {
    init_normal(a1, 0.0, 1.0, rng);
  }
  // fwd(tape, a_k, k) records the network and returns the predicted velocity (B, D).
  template <class F>
  float run(const F& fwd) {
    init_normal(a0, 0.0, 1.0, rng);
    init_uniform(k, 0.0, 1.0, rng);
    for (int64_t b = 0; b < B; ++b)
      for (int64_t d = 0; d < D; ++d) {
        const int64_t i = b * D + d;
        ak[i] = (1 - k[b]) * a0[i] + k[b] * a1[i];
        target[i] = a1[i] - a0[i];
      }
    tape.clear();
    opt.zero_grad();
    Var<float> pred = fwd(tape, ak.data(), k.data());
    Var<float> loss = ad::mse(pred, tape.constant(target.data(), pred.shape()));
    tape.backward(loss);
    clip_grad_norm(params, 1.0);
    opt.step();
    ema.update();
    return tape.item(loss);
  }
};

// Allocations during f(): {all, from code other than libgomp/libdnnl}.
template <class F>
std::pair<long, long> allocations_during(F&& f) {
  if (g_num_ranges == 0) dl_iterate_phdr(collect_ranges, nullptr);
  const long a0 = g_allocs.load(), r0 = g_runtime_allocs.load();
  f();
  const long all = g_allocs.load() - a0, runtime = g_runtime_allocs.load() - r0;
  return {all, all - runtime};
}

TEST(TrainingStep, CounterSeesAllocations) {
  auto [all, own] = allocations_during([] {
    void* volatile p = std::malloc(64);
    std::free(p);
    auto* q = new std::vector<int>(100);
    delete q;
  });
  EXPECT_GE(all, 2);  // the compiler may elide one new/delete pair
  EXPECT_EQ(own, all);
}

TEST(TrainingStep, OptimiserEmaAndClippingAllocateNothing) {
  Rng rng(3);
  MLP<float> mlp({16, 256, 256, 8}, rng);  // the 256x256 weight takes the multi-threaded path
  ParamList<float> ps = mlp.parameters();
  AdamW<float> adamw(ps, {.lr = 1e-3});
  SGD<float> sgd(ps, {.lr = 1e-3, .momentum = 0.9});
  EMA<float> ema(ps);
  auto work = [&] {
    for (auto* p : ps) p->grad.fill(0.01f);
    clip_grad_norm(ps, 0.1);
    adamw.step();
    sgd.step();
    ema.update();
    adamw.zero_grad();
  };
  work();  // first use of the OpenMP thread pool
  auto [all, own] = allocations_during([&] {
    for (int i = 0; i < 5; ++i) work();
  });
  EXPECT_EQ(all, 0) << "allocations in 5 optimiser/EMA/clipping rounds";
  EXPECT_EQ(own, 0);
  EXPECT_NE(mlp.layer(1).weight().value[0], 0.0f);
}

// The whole step: nothing outside the OpenMP runtime and the GEMM library may allocate, and the
// total per step must be the same every step (steady state: no growth, no leak).
template <class Net, class F>
void expect_steady_state(Step<Net>& s, const F& fwd, Param<float>& probe) {
  s.run(fwd);
  s.run(fwd);
  const float* w0 = probe.value.data();
  const float* g0 = probe.grad.data();
  const auto stats = s.tape.stats();
  std::vector<long> per_step_all;
  for (int i = 0; i < 4; ++i) {
    float loss = 0;
    auto [all, own] = allocations_during([&] { loss = s.run(fwd); });
    EXPECT_EQ(own, 0) << "allocations by symflow code in steady-state step " << i;
    EXPECT_TRUE(std::isfinite(loss));
    per_step_all.push_back(all);
  }
  for (long a : per_step_all) EXPECT_EQ(a, per_step_all[0]) << "allocations per step vary";
  // Allocations made inside libgomp/libdnnl on behalf of the step (reported, not asserted zero:
  // they are the GEMM library's scratch and the OpenMP runtime's one-thread teams).
  ::testing::Test::RecordProperty("runtime_allocations_per_step",
                                  static_cast<int>(per_step_all[0]));
  EXPECT_EQ(probe.value.data(), w0);
  EXPECT_EQ(probe.grad.data(), g0);
  EXPECT_EQ(s.tape.stats().arena_allocations, stats.arena_allocations);
  EXPECT_EQ(s.tape.stats().arena_capacity, stats.arena_capacity);
  EXPECT_EQ(s.tape.stats().heap_growths, stats.heap_growths);
}

TEST(TrainingStep, MLPStepAllocatesNothingAfterWarmup) {
  Rng rng(1);
  SinusoidalTimeEmbedding<float> temb(16, {.scale = 100.0});
  MLP<float> mlp({32 + 16, 64, 64, 32}, rng, {.act = ad::Act::kSiLU});
  Step<MLP<float>> s(mlp, 32, 32);
  auto fwd = [&](Tape<float>& t, const float* ak, const float* k) {
    Var<float> x = t.input(ak, {32, 32});
    Var<float> e = temb.forward(t.input(k, {32}));
    return mlp.forward(ad::concat({x, e}, 1));
  };
  const float first = s.run(fwd);
  expect_steady_state(s, fwd, mlp.layer(0).weight());
  EXPECT_NE(first, s.run(fwd));
}

TEST(TrainingStep, TransformerStepAllocatesNothingAfterWarmup) {
  Rng rng(2);
  Linear<float> emb(2, 16, rng);
  LearnedPositionalEmbedding<float> pos(8, 16, rng);
  TransformerEncoder<float> enc({.d_model = 16, .heads = 2, .ffn = 32, .layers = 2}, rng);
  Linear<float> head(16, 2, rng);
  struct Net : Module<float> {
    Net(Linear<float>& e, LearnedPositionalEmbedding<float>& p, TransformerEncoder<float>& t,
        Linear<float>& h) {
      add_module("emb", &e);
      add_module("pos", &p);
      add_module("enc", &t);
      add_module("head", &h);
    }
  } net(emb, pos, enc, head);
  Step<Net> s(net, 4, 16);
  auto fwd = [&](Tape<float>& t, const float* ak, const float*) {
    Var<float> x = emb.forward(t.input(ak, {4, 8, 2}));
    return ad::reshape(head.forward(enc.forward(pos.forward(x))), {4, 16});
  };
  expect_steady_state(s, fwd, enc.block(1).attn().wq().weight());
}

}  // namespace
}  // namespace symflow::nn
