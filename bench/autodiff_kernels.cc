// Google Benchmark micro-benchmarks of autodiff's element-wise and attention kernels at the
// paper-budget shapes of bench/flowmatch_train_step (docs/benchmarks.md, "Kernels"):
//   BM_LinearAct/<act>    linear (256 rows, 256 -> 1024) with a fused activation, forward +
//                         backward, and the same GEMMs without activation (act none) as the floor
//   BM_Attention/<D>      fused attention, B = 256, T = 19 tokens, 4 heads of size D,
//                         forward + backward
//   BM_C2Linear/<width>   ad::c2_linear (regular^(width/2) -> regular^(width/2), SiLU) against
//                         ad::linear of the same width (BM_DenseLinear/<width>)
//   BM_C2LinearFFN        c2_linear with GELU at the etransformer's FFN shape
// Threads: OMP_NUM_THREADS (the kernels' own OpenMP loops).
//   bench_autodiff_kernels [--benchmark_filter=Attention] [--benchmark_repetitions=5]
#include <benchmark/benchmark.h>

#include <cstdint>

#include "autodiff/gradcheck.h"
#include "autodiff/ops.h"

namespace {

using namespace symflow::ad;

// Forward + sum + backward of f on a fresh recording of the same tape (no allocation after the
// first iteration: the arena keeps its blocks).
template <class F>
void run_steps(benchmark::State& state, F&& f) {
  Tape<float> tape;
  for (auto _ : state) {
    tape.clear();
    Var<float> loss = sum(f(tape));
    tape.backward(loss);
    benchmark::DoNotOptimize(loss.value());
  }
}

void BM_LinearAct(benchmark::State& state) {
  const Act act = static_cast<Act>(state.range(0));
  Param<float> x("x", {256, 256}), W("W", {1024, 256}), b("b", {1024});
  randomize(x.value, 1, -1, 1);
  randomize(W.value, 2, -0.06, 0.06);
  randomize(b.value, 3, -0.1, 0.1);
  state.SetLabel(act_name(act));
  run_steps(state, [&](Tape<float>& t) { return linear(t.param(x), t.param(W), t.param(b), act); });
  state.SetItemsProcessed(state.iterations() * 256 * 1024);
}
BENCHMARK(BM_LinearAct)
    ->Arg(int(Act::kNone))
    ->Arg(int(Act::kSiLU))
    ->Arg(int(Act::kGELU))
    ->Arg(int(Act::kGELUErf))
    ->Arg(int(Act::kMish))
    ->Unit(benchmark::kMicrosecond);

void BM_Attention(benchmark::State& state) {
  const int64_t D = state.range(0), H = 4, B = 256, T = 19;
  Param<float> q("q", {B, T, H * D}), k("k", {B, T, H * D}), v("v", {B, T, H * D});
  randomize(q.value, 4, -1, 1);
  randomize(k.value, 5, -1, 1);
  randomize(v.value, 6, -1, 1);
  run_steps(state, [&](Tape<float>& t) {
    return attention(t.param(q), t.param(k), t.param(v), int(H));
  });
  state.SetItemsProcessed(state.iterations() * B * H);
}
BENCHMARK(BM_Attention)->Arg(16)->Arg(32)->Unit(benchmark::kMicrosecond);

void BM_C2Linear(benchmark::State& state) {
  const int64_t w = state.range(0), m = w / 2;
  Param<float> x("x", {256, w}), W0("W0", {m, m}), W1("W1", {m, m}), b("b", {m});
  randomize(x.value, 7, -1, 1);
  randomize(W0.value, 8, -0.1, 0.1);
  randomize(W1.value, 9, -0.1, 0.1);
  randomize(b.value, 10, -0.1, 0.1);
  run_steps(state, [&](Tape<float>& t) {
    return c2_linear(t.param(x), t.param(W0), t.param(W1), t.param(b), Act::kSiLU);
  });
}
BENCHMARK(BM_C2Linear)->Arg(256)->Arg(512)->Unit(benchmark::kMicrosecond);

// The etransformer's first FFN layer at the paper budget: 256 x 19 tokens, regular^32 ->
// regular^128, GELU (its epilogue is a large part of that layer).
void BM_C2LinearFFN(benchmark::State& state) {
  Param<float> x("x", {4864, 64}), W0("W0", {128, 32}), W1("W1", {128, 32}), b("b", {128});
  randomize(x.value, 7, -1, 1);
  randomize(W0.value, 8, -0.3, 0.3);
  randomize(W1.value, 9, -0.3, 0.3);
  randomize(b.value, 10, -0.1, 0.1);
  run_steps(state, [&](Tape<float>& t) {
    return c2_linear(t.param(x), t.param(W0), t.param(W1), t.param(b), Act::kGELU);
  });
}
BENCHMARK(BM_C2LinearFFN)->Unit(benchmark::kMicrosecond);

void BM_DenseLinear(benchmark::State& state) {
  const int64_t w = state.range(0);
  Param<float> x("x", {256, w}), W("W", {w, w}), b("b", {w});
  randomize(x.value, 7, -1, 1);
  randomize(W.value, 8, -0.1, 0.1);
  randomize(b.value, 10, -0.1, 0.1);
  run_steps(state, [&](Tape<float>& t) {
    return linear(t.param(x), t.param(W), t.param(b), Act::kSiLU);
  });
}
BENCHMARK(BM_DenseLinear)->Arg(256)->Arg(512)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
