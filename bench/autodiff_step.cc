// Forward + MSE + backward of the anchor workloads' networks on the bare tape, timed per step.
//
//   W1 74 -> 512 -> 512 -> 512 -> 32, SiLU, batch 256
//   W2 410 -> 1024 x3 -> 320, SiLU, batch 256
//   W3 19 tokens of width 128, 4 pre-norm transformer layers (4 heads, FFN 512 GELU), batch 64
//      (token embedding and head included as plain linears)
//   W4 74 -> 256 -> 256 -> 256 -> 32, SiLU, batch 64
//
// Usage: bench_autodiff_step [steps=200] [norm=layer|rms] [only=W1,W3]
// Prints one line per workload: median, p25, p75 ms per step over `steps` steps after 20 warm-up
// steps (oneDNN JIT-compiles each new GEMM shape on first use). Threads: OMP_NUM_THREADS.
#include <omp.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "autodiff/gemm.h"
#include "autodiff/gradcheck.h"
#include "autodiff/ops.h"

namespace {

using namespace symflow::ad;

struct Linear {
  Param<float> W, b;
  Linear(int64_t in, int64_t out, uint64_t seed) : W("W", {out, in}), b("b", {out}) {
    const double s = 1.0 / std::sqrt(static_cast<double>(in));
    randomize(W.value, seed, -s, s);
    randomize(b.value, seed + 1, -s, s);
  }
  Var<float> operator()(Tape<float>& t, Var<float> x, Act act = Act::kNone) {
    return linear(x, t.param(W), t.param(b), act);
  }
};

struct Mlp {
  std::vector<std::unique_ptr<Linear>> layers;
  Mlp(std::vector<int64_t> sizes) {
    for (std::size_t k = 0; k + 1 < sizes.size(); ++k)
      layers.push_back(std::make_unique<Linear>(sizes[k], sizes[k + 1], 10 + k));
  }
  Var<float> operator()(Tape<float>& t, Var<float> x) {
    for (std::size_t k = 0; k < layers.size(); ++k)
      x = (*layers[k])(t, x, k + 1 < layers.size() ? Act::kSiLU : Act::kNone);
    return x;
  }
};

struct Block {
  Param<float> g1, b1, g2, b2;
  Linear q, k, v, o, f1, f2;
  bool rms;
  Block(int64_t d, uint64_t seed, bool rms_norm)
      : g1("g1", {d}),
        b1("b1", {d}),
        g2("g2", {d}),
        b2("b2", {d}),
        q(d, d, seed),
        k(d, d, seed + 2),
        v(d, d, seed + 4),
        o(d, d, seed + 6),
        f1(d, 4 * d, seed + 8),
        f2(4 * d, d, seed + 10),
        rms(rms_norm) {
    g1.value.fill(1);
    g2.value.fill(1);
  }
  Var<float> norm(Tape<float>& t, Var<float> x, Param<float>& g, Param<float>& b) {
    return rms ? rms_norm(x, t.param(g)) : layer_norm(x, t.param(g), t.param(b));
  }
  Var<float> operator()(Tape<float>& t, Var<float> x) {
    Var<float> n = norm(t, x, g1, b1);
    Var<float> a = attention(q(t, n), k(t, n), v(t, n), 4);
    x = add(x, o(t, a));
    n = norm(t, x, g2, b2);
    return add(x, f2(t, f1(t, n, Act::kGELU)));
  }
};

double median_ms(std::vector<double> v, double* p25, double* p75) {
  std::sort(v.begin(), v.end());
  *p25 = v[v.size() / 4];
  *p75 = v[(3 * v.size()) / 4];
  return v[v.size() / 2];
}

std::string g_only;  // run only the workloads whose name is in this list (empty: all)

void run(const char* name, int steps, const std::function<void(Tape<float>&)>& step) {
  const std::string base = std::string(name).substr(0, 2);
  if (!g_only.empty() && g_only.find(base) == std::string::npos) return;
  Tape<float> t;
  for (int s = 0; s < 20; ++s) {
    t.clear();
    step(t);
  }
  std::vector<double> ms;
  rusage ru0, ru1;
  getrusage(RUSAGE_SELF, &ru0);
  for (int s = 0; s < steps; ++s) {
    const auto t0 = std::chrono::steady_clock::now();
    t.clear();
    step(t);
    const auto t1 = std::chrono::steady_clock::now();
    ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
  }
  getrusage(RUSAGE_SELF, &ru1);
  const double faults = double(ru1.ru_minflt - ru0.ru_minflt) / steps;
  double p25, p75;
  const double med = median_ms(ms, &p25, &p75);
  const TapeStats st = t.stats();
  std::printf(
      "%-4s fwd+bwd median_ms=%.3f p25_ms=%.3f p75_ms=%.3f nodes=%lld arena_MB=%.1f "
      "faults/step=%.1f\n",
      name, med, p25, p75, static_cast<long long>(st.nodes), st.arena_capacity * 4.0 / 1e6, faults);
}

}  // namespace

int main(int argc, char** argv) {
  const int steps = argc > 1 ? std::atoi(argv[1]) : 200;
  const bool rms = argc > 2 && std::string(argv[2]) == "rms";
  if (argc > 3) g_only = argv[3];
  std::printf("threads=%d steps=%d norm=%s\n", omp_get_max_threads(), steps, rms ? "rms" : "layer");

  auto mlp_workload = [&](const char* name, std::vector<int64_t> sizes, int64_t B) {
    Mlp net(sizes);
    Tensor<float> x({B, sizes.front()}), y({B, sizes.back()});
    randomize(x, 1);
    randomize(y, 2);
    run(name, steps, [&](Tape<float>& t) {
      Var<float> loss = mse(net(t, t.input(x)), t.constant(y));
      t.backward(loss);
    });
    if (!g_only.empty() && g_only.find(name) == std::string::npos) return;
    // The same GEMMs alone (forward x W^T, dX = dZ W except for the first layer, dW = dZ^T X),
    // timed in the same conditions: the step's floor on this machine right now.
    std::vector<Tensor<float>> acts, grads;
    for (int64_t s : sizes) {
      acts.emplace_back(Shape{B, s}, 0.1f);
      grads.emplace_back(Shape{B, s}, 0.1f);
    }
    std::vector<Tensor<float>> dW;
    for (std::size_t k = 0; k + 1 < sizes.size(); ++k)
      dW.emplace_back(Shape{sizes[k + 1], sizes[k]});
    std::string gname = std::string(name) + "-gemm";
    run(gname.c_str(), steps, [&](Tape<float>&) {
      for (std::size_t k = 0; k + 1 < sizes.size(); ++k)
        gemm<float>(false, true, B, sizes[k + 1], sizes[k], 1.f, acts[k].data(), sizes[k],
                    net.layers[k]->W.value.data(), sizes[k], 0.f, acts[k + 1].data(), sizes[k + 1]);
      for (std::size_t k = sizes.size() - 1; k-- > 0;) {
        if (k > 0)
          gemm<float>(false, false, B, sizes[k], sizes[k + 1], 1.f, grads[k + 1].data(),
                      sizes[k + 1], net.layers[k]->W.value.data(), sizes[k], 0.f, grads[k].data(),
                      sizes[k]);
        gemm<float>(true, false, sizes[k + 1], sizes[k], B, 1.f, grads[k + 1].data(), sizes[k + 1],
                    acts[k].data(), sizes[k], 1.f, dW[k].data(), sizes[k]);
      }
    });
  };
  mlp_workload("W1", {74, 512, 512, 512, 32}, 256);
  mlp_workload("W2", {410, 1024, 1024, 1024, 320}, 256);
  {
    const int64_t B = 64, T = 19, D = 128;
    Linear embed(32, D, 100), head(D, 2, 200);
    std::vector<std::unique_ptr<Block>> blocks;
    for (int l = 0; l < 4; ++l) blocks.push_back(std::make_unique<Block>(D, 300 + 20 * l, rms));
    Tensor<float> x({B, T, 32}), y({B, T, 2});
    randomize(x, 3);
    randomize(y, 4);
    run("W3", steps / 4 + 1, [&](Tape<float>& t) {
      Var<float> h = embed(t, t.input(x));
      for (auto& b : blocks) h = (*b)(t, h);
      Var<float> loss = mse(head(t, h), t.constant(y));
      t.backward(loss);
    });
  }
  mlp_workload("W4", {74, 256, 256, 256, 32}, 64);
  return 0;
}
