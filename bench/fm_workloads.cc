// The four flow-matching anchor workloads, each a full training step:
//   batch prep (t ~ U(0, 1) (B, 1), noise ~ N(0, 1) (B, A), x_t = (1 - t) noise + t a,
//   target = a - noise) + forward + MSE + backward + AdamW(lr 1e-4, weight decay 0.01),
// and batch-1 inference latency (one velocity evaluation; a 10-step Euler sample) for W1 and W3.
//
//   W1 fm_mlp_pusht        concat(obs 10, x_t 32, time emb 32) = 74 -> 512 -> 512 -> 512 -> 32,
//                          SiLU, batch 256
//   W2 fm_mlp_bimanual     58 + 320 + 32 = 410 -> 1024 x3 -> 320, SiLU, batch 256
//   W3 fm_transformer      19 tokens (16 action tokens dim 2, 2 obs tokens dim 5, 1 time token
//                          dim 32), each embedded to 128, learned positions, 4 pre-norm layers,
//                          4 heads, FFN 512 GELU, final norm, head on the action tokens -> 2,
//                          batch 64
//   W4 fm_mlp_pusht_small  W1 with hidden 256, batch 64
//
// The definitions, FLOP estimate and output lines follow the PyTorch reference benchmark of the
// project's performance anchors, so the two can be compared line by line:
//   W1 fm_mlp_pusht median_ms=... steps_per_s=... est_gflops=... | p25_ms=... p75_ms=... ...
// FLOP per step = 6 * (weights of every linear layer, biases excluded) * rows it is applied to,
// plus for the transformer 3 * 4 * T^2 * d per layer per sample (QK^T and AV, fwd + bwd).
//
// Usage: bench_fm_workloads [--threads 2] [--steps 100] [--warmup 10] [--only W1[,W3]]
//                           [--norm layernorm|rmsnorm] [--no-infer] [--infer-iters 200]
//                           [--clock wall|cpu] [--gemm]
// --gemm adds a line per training workload: its GEMM floor (one step's GEMMs replayed alone,
// bench/gemm_replay.h), "W2 fm_mlp_bimanual gemm_floor calls=... gemm_alone_ms=...".
#include <omp.h>
#include <sys/resource.h>
#include <time.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "autodiff/ops.h"
#include "autodiff/tape.h"
#include "bench/gemm_replay.h"
#include "common/fast_normal.h"
#include "common/openmp_wait.h"
#include "nn/init.h"
#include "nn/layers.h"
#include "nn/optim.h"
#include "nn/transformer.h"

namespace {

using symflow::ad::Act;
using symflow::ad::Tape;
using symflow::ad::Tensor;
using symflow::ad::Var;
namespace nn = symflow::nn;
namespace ad = symflow::ad;

// The anchor's time embedding: 32 features, frequencies exp(-log(1e4) i / 16) times 100.
constexpr int64_t kTimeEmb = 32;
const nn::SinusoidalOptions kTimeOptions{.scale = 100.0, .half_minus_one = false};

// A velocity network v(obs, x_t, t): obs (B, obs_dim), x_t (B, act_dim), t (B, 1) -> (B, act_dim).
class VelocityNet : public nn::Module<float> {
 public:
  virtual Var<float> forward(Var<float> obs, Var<float> xt, Var<float> t) = 0;
  virtual double flops_per_sample() = 0;
};

class FMMLP : public VelocityNet {
 public:
  FMMLP(int64_t obs_dim, int64_t act_dim, int64_t hidden, nn::Rng& rng)
      : temb_(kTimeEmb, kTimeOptions),
        net_({obs_dim + act_dim + kTimeEmb, hidden, hidden, hidden, act_dim}, rng,
             {.act = Act::kSiLU}) {
    add_module("net", &net_);
  }
  Var<float> forward(Var<float> obs, Var<float> xt, Var<float> t) override {
    return net_.forward(ad::concat({obs, xt, temb_.forward(t)}, 1));
  }
  double flops_per_sample() override {
    double w = 0;
    for (int64_t i = 0; i < net_.num_layers(); ++i) w += net_.layer(i).weight().value.numel();
    return 6 * w;
  }

 private:
  nn::SinusoidalTimeEmbedding<float> temb_;
  nn::MLP<float> net_;
};

class FMTransformer : public VelocityNet {
 public:
  static constexpr int64_t kHorizon = 16, kAct = 2, kNObs = 2, kObs = 5, kD = 128;
  static constexpr int64_t kTokens = kHorizon + kNObs + 1;
  FMTransformer(nn::NormLayer norm, nn::Rng& rng)
      : temb_(kTimeEmb, kTimeOptions),
        emb_act_(kAct, kD, rng),
        emb_obs_(kObs, kD, rng),
        emb_t_(kTimeEmb, kD, rng),
        pos_(kTokens, kD, rng),
        enc_({.d_model = kD, .heads = 4, .ffn = 512, .norm = norm, .layers = 4}, rng),
        head_(kD, kAct, rng) {
    add_module("emb_act", &emb_act_);
    add_module("emb_obs", &emb_obs_);
    add_module("emb_t", &emb_t_);
    add_module("pos", &pos_);
    add_module("enc", &enc_);
    add_module("head", &head_);
  }
  Var<float> forward(Var<float> obs, Var<float> xt, Var<float> t) override {
    const int64_t B = xt.shape()[0];
    Var<float> ta = emb_act_.forward(ad::reshape(xt, {B, kHorizon, kAct}));     // (B, 16, d)
    Var<float> to = emb_obs_.forward(ad::reshape(obs, {B, kNObs, kObs}));       // (B, 2, d)
    Var<float> tt = ad::reshape(emb_t_.forward(temb_.forward(t)), {B, 1, kD});  // (B, 1, d)
    Var<float> h = enc_.forward(pos_.forward(ad::concat({ta, to, tt}, 1)));     // (B, 19, d)
    Var<float> y = head_.forward(ad::slice(h, 1, 0, kHorizon));                 // (B, 16, 2)
    return ad::reshape(y, {B, kHorizon * kAct});
  }
  double flops_per_sample() override {
    auto w = [](nn::Linear<float>& l) { return static_cast<double>(l.weight().value.numel()); };
    double f = 6 * (w(emb_act_) * kHorizon + w(emb_obs_) * kNObs + w(emb_t_) + w(head_) * kHorizon);
    auto& b = enc_.block(0);
    const double per_layer =
        w(b.attn().wq()) + w(b.attn().wk()) + w(b.attn().wv()) + w(b.attn().wo()) + 2.0 * kD * 512;
    f += 6 * per_layer * kTokens * enc_.num_layers();
    f += 3.0 * 4 * kTokens * kTokens * kD * enc_.num_layers();
    return f;
  }

 private:
  nn::SinusoidalTimeEmbedding<float> temb_;
  nn::Linear<float> emb_act_, emb_obs_, emb_t_;
  nn::LearnedPositionalEmbedding<float> pos_;
  nn::TransformerEncoder<float> enc_;
  nn::Linear<float> head_;
};

struct Workload {
  std::string key, name;
  int64_t obs_dim, act_dim, batch;
};

std::unique_ptr<VelocityNet> build(const std::string& key, nn::NormLayer norm, nn::Rng& rng) {
  if (key == "W1") return std::make_unique<FMMLP>(10, 32, 512, rng);
  if (key == "W2") return std::make_unique<FMMLP>(58, 320, 1024, rng);
  if (key == "W3") return std::make_unique<FMTransformer>(norm, rng);
  return std::make_unique<FMMLP>(10, 32, 256, rng);
}

// Standard normals for the batch prep: Box-Muller, both outputs used (sin 2 pi u = cos 2 pi
// (u - 1/4)), the uniforms drawn first and transformed in a vectorised loop (common/fast_normal.h,
// as the trainer's noise). The uniforms' buffer is kept across calls (no allocation per step).
void fill_normal(float* x, int64_t n, nn::Rng& rng) {
  static std::vector<double> u;
  const int64_t pairs = (n + 1) / 2;
  u.resize(size_t(2 * pairs));
  for (int64_t i = 0; i < pairs; ++i) {
    u[size_t(i)] = 1.0 - nn::uniform01(rng);
    u[size_t(pairs + i)] = nn::uniform01(rng);
  }
  const double* u1 = u.data();
  const double* u2 = u.data() + pairs;
  for (int64_t i = 0; i < n / 2; ++i) {
    const double r = std::sqrt(-2.0 * symflow::fast_log(u1[i]));
    x[2 * i] = static_cast<float>(r * symflow::fast_cos_2pi(u2[i]));
    x[2 * i + 1] = static_cast<float>(r * symflow::fast_cos_2pi(u2[i] - 0.25));
  }
  if (n % 2) x[n - 1] = static_cast<float>(symflow::fast_box_muller(u1[pairs - 1], u2[pairs - 1]));
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Python's statistics.quantiles(v, n=4) (method 'exclusive'): the i-th quartile, i = 1..3.
double quartile(std::vector<double> v, int i) {
  std::sort(v.begin(), v.end());
  const int64_t m = static_cast<int64_t>(v.size()) + 1;
  int64_t j = i * m / 4;
  const int64_t delta = i * m - j * 4;
  j = std::clamp<int64_t>(j, 1, static_cast<int64_t>(v.size()) - 1);
  return (v[j - 1] * (4 - delta) + v[j] * delta) / 4.0;
}

// Minor page faults of the process so far (each costs about 10 us on these machines).
long minor_faults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_minflt;
}

// The clock of every timing: wall time (steady_clock, as the PyTorch anchor's perf_counter), or
// with --clock cpu the CPU time of the whole process (all threads), which a loaded machine
// distorts much less than wall time at one thread (the anchor's time.process_time).
bool g_cpu_clock = false;

double now_s() {
  if (g_cpu_clock) {
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
  }
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void bench_train(const Workload& w, VelocityNet& model, int steps, int warmup, bool gemm_floor) {
  const int64_t B = w.batch, A = w.act_dim;
  nn::ParamList<float> params = model.parameters();
  nn::AdamW<float> opt(params, {.lr = 1e-4});
  nn::Rng rng(0);
  Tensor<float> obs({B, w.obs_dim}), act({B, A});
  fill_normal(obs.data(), obs.numel(), rng);
  fill_normal(act.data(), act.numel(), rng);
  Tensor<float> t({B, 1}), noise({B, A}), xt({B, A}), target({B, A});
  Tape<float> tape;
  auto step = [&] {
    for (int64_t b = 0; b < B; ++b) t[b] = static_cast<float>(nn::uniform01(rng));
    fill_normal(noise.data(), noise.numel(), rng);
    for (int64_t b = 0; b < B; ++b)
      for (int64_t j = 0; j < A; ++j) {
        const int64_t i = b * A + j;
        xt[i] = (1 - t[b]) * noise[i] + t[b] * act[i];
        target[i] = act[i] - noise[i];
      }
    tape.clear();
    Var<float> pred = model.forward(tape.input(obs), tape.input(xt), tape.input(t));
    Var<float> loss = ad::mse(pred, tape.constant(target));
    opt.zero_grad();
    tape.backward(loss);
    opt.step();
    return tape.item(loss);
  };
  for (int i = 0; i < warmup; ++i) step();
  std::vector<double> ts;
  float loss = 0;
  const long faults0 = minor_faults();
  for (int i = 0; i < steps; ++i) {
    const double t0 = now_s();
    loss = step();
    ts.push_back(now_s() - t0);
  }
  const double faults_per_step = static_cast<double>(minor_faults() - faults0) / steps;
  const double med = median(ts);
  const double flop = model.flops_per_sample() * B;
  std::printf(
      "%s %s median_ms=%.3f steps_per_s=%.1f est_gflops=%.1f | p25_ms=%.3f p75_ms=%.3f "
      "min_ms=%.3f batch=%lld gflop_per_step=%.4f params=%lld loss=%.4f faults_per_step=%.1f\n",
      w.key.c_str(), w.name.c_str(), med * 1e3, 1 / med, flop / med / 1e9, quartile(ts, 1) * 1e3,
      quartile(ts, 3) * 1e3, *std::min_element(ts.begin(), ts.end()) * 1e3,
      static_cast<long long>(B), flop / 1e9, static_cast<long long>(model.num_parameters()), loss,
      faults_per_step);
  if (gemm_floor) {
    // One step's GEMMs replayed alone (bench/gemm_replay.h): the step's time if nothing but its
    // GEMMs ran, at the rate the library reaches on these shapes here.
    const auto calls = symflow::bench::record_gemms([&] { step(); });
    symflow::bench::GemmReplay replay(calls, /*distinct=*/true);
    const double alone_ms = replay.median_ms(9);
    const double gflop = symflow::bench::total_flops(calls) * 1e-9;
    std::printf("%s %s gemm_floor calls=%zu gemm_gflop_per_step=%.4f gemm_alone_ms=%.3f "
                "gemm_alone_gflops=%.1f gemm_alone_over_step=%.2f\n",
                w.key.c_str(), w.name.c_str(), calls.size(), gflop, alone_ms,
                gflop / alone_ms * 1e3, alone_ms / (med * 1e3));
  }
  std::fflush(stdout);
}

void bench_infer(const Workload& w, VelocityNet& model, int iters) {
  const int64_t A = w.act_dim;
  nn::Rng rng(1);
  Tensor<float> obs({1, w.obs_dim}), x0({1, A}), x({1, A}), t({1, 1});
  fill_normal(obs.data(), obs.numel(), rng);
  fill_normal(x0.data(), x0.numel(), rng);
  Tape<float> tape;
  tape.set_grad_enabled(false);
  auto velocity = [&] {
    tape.clear();
    t[0] = 0.5f;
    Var<float> v = model.forward(tape.input(obs), tape.input(x0), tape.input(t));
    return v.value()[0];
  };
  auto sample = [&] {
    const int nfe = 10;
    const float dt = 1.0f / nfe;
    fill_normal(x.data(), x.numel(), rng);
    for (int i = 0; i < nfe; ++i) {
      tape.clear();
      t[0] = static_cast<float>(i) * dt;
      Var<float> v = model.forward(tape.input(obs), tape.input(x), tape.input(t));
      const float* vv = v.value();
      for (int64_t j = 0; j < A; ++j) x[j] += dt * vv[j];
    }
    return x[0];
  };
  volatile float sink = 0;
  auto run = [&](auto&& fn, const char* label, int n) {
    for (int i = 0; i < std::max(10, n / 10); ++i) sink = sink + fn();
    std::vector<double> ts;
    for (int i = 0; i < n; ++i) {
      const double t0 = now_s();
      sink = sink + fn();
      ts.push_back(now_s() - t0);
    }
    std::printf("%s-infer %s %s median_ms=%.4f min_ms=%.4f p75_ms=%.4f n=%d\n", w.key.c_str(),
                w.name.c_str(), label, median(ts) * 1e3,
                *std::min_element(ts.begin(), ts.end()) * 1e3, quartile(ts, 3) * 1e3, n);
    std::fflush(stdout);
  };
  run(velocity, "velocity_b1", iters);
  run(sample, "sample10euler_b1", std::max(20, iters / 4));
}

}  // namespace

int main(int argc, char** argv) {
  symflow::default_openmp_wait(argv);  // the symflow program's policy (common/openmp_wait.h)
  CLI::App app{"symflow flow-matching training-step and inference benchmark (W1-W4)"};
  int threads = 2, steps = 100, warmup = 10, infer_iters = 200;
  std::string only = "W1,W2,W3,W4", norm_name = "layernorm", clock_name = "wall";
  bool no_infer = false, gemm_floor = false;
  app.add_option("--threads", threads, "OpenMP threads (GEMM and element-wise kernels)");
  app.add_option("--steps", steps, "timed training steps per workload (>= 50)");
  app.add_option("--warmup", warmup, "untimed steps first");
  app.add_option("--only,--workloads", only, "comma-separated subset of W1,W2,W3,W4");
  app.add_option("--norm", norm_name, "W3's norm: layernorm (as the PyTorch anchor) or rmsnorm");
  app.add_flag("--no-infer", no_infer, "skip the batch-1 latency measurements");
  app.add_flag("--gemm", gemm_floor,
               "after each training workload, its GEMM floor: one step's GEMMs replayed alone");
  app.add_option("--clock", clock_name, "wall (default) or cpu (process CPU time)");
  app.add_option("--infer-iters", infer_iters, "velocity evaluations timed (samples: a quarter)");
  CLI11_PARSE(app, argc, argv);
  try {
    if (steps < 1) throw std::invalid_argument("--steps must be >= 1");
    const nn::NormLayer norm = nn::parse_norm(norm_name);
    if (clock_name != "wall" && clock_name != "cpu")
      throw std::invalid_argument("--clock must be wall or cpu, got '" + clock_name + "'");
    g_cpu_clock = clock_name == "cpu";
    omp_set_num_threads(threads);
    const std::vector<Workload> all = {{"W1", "fm_mlp_pusht", 10, 32, 256},
                                       {"W2", "fm_mlp_bimanual", 58, 320, 256},
                                       {"W3", "fm_transformer", 10, 32, 64},
                                       {"W4", "fm_mlp_pusht_small", 10, 32, 64}};
    const char* spin = std::getenv("GOMP_SPINCOUNT");
    const char* policy = std::getenv("OMP_WAIT_POLICY");
    std::printf("# symflow GOMP_SPINCOUNT=%s OMP_WAIT_POLICY=%s\n", spin ? spin : "(unset)",
                policy ? policy : "(unset)");
    std::printf("# symflow threads=%d steps=%d warmup=%d gemm=oneDNN W3norm=%s clock=%s\n", threads,
                steps, warmup, norm == nn::NormLayer::kRMSNorm ? "RMSNorm" : "LayerNorm",
                clock_name.c_str());
    std::stringstream ss(only);
    std::string key;
    while (std::getline(ss, key, ',')) {
      auto it =
          std::find_if(all.begin(), all.end(), [&](const Workload& w) { return w.key == key; });
      if (it == all.end()) throw std::invalid_argument("unknown workload '" + key + "'");
      nn::Rng rng(0);
      std::unique_ptr<VelocityNet> model = build(key, norm, rng);
      bench_train(*it, *model, steps, warmup, gemm_floor);
      if (!no_infer && (key == "W1" || key == "W3")) bench_infer(*it, *model, infer_iters);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_fm_workloads: %s\n", e.what());
    return 1;
  }
  return 0;
}
