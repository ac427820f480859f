// Step time (forward + backward, float) of an equivariant hidden layer against a dense layer of the
// same width: C2 regular features, width n = 2 m (regular^m). In Fourier coordinates the C2 ELinear
// is two (n/2 x n/2) GEMMs, half the multiply-adds of nn::Linear(n, n).
// Usage: bench_equivariance_elinear [rows=256] [reps=30]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <vector>

#include "equivariance/layers.h"
#include "nn/layers.h"

using namespace symflow;

namespace {

// CPU time of the calling thread: with OMP_NUM_THREADS=1 it is the work of one step, and it is
// far less disturbed by other jobs on a shared machine than wall-clock time.
double thread_ms() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

template <class F>
double median_ms(F f, int reps) {
  for (int i = 0; i < 5; ++i) f();
  std::vector<double> t;
  for (int i = 0; i < reps; ++i) {
    const double t0 = thread_ms();
    f();
    t.push_back(thread_ms() - t0);
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  const int rows = argc > 1 ? std::atoi(argv[1]) : 256;
  const int reps = argc > 2 ? std::atoi(argv[2]) : 30;
  auto G = eq::c2();
  std::printf("rows = %d, median thread CPU time of %d steps (forward + backward), float\n\n", rows,
              reps);
  std::printf(
      "| width | Linear ms | ELinear ms | ratio | Linear+act x3 ms | ELinear+EPointwise x3 ms | "
      "ratio | MACs ratio |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  for (int n : {256, 512, 1024}) {
    auto hid = eq::multiple(eq::regular(G), n / 2);
    nn::Rng rng(0);
    nn::Linear<float> lin(n, n, rng);
    eq::ELinear<float> elin(hid, hid, rng);
    eq::EPointwise<float> eact(hid, ad::Act::kSiLU);
    std::vector<float> x(size_t(rows) * n), seed(size_t(rows) * n, 1.0f);
    for (size_t i = 0; i < x.size(); ++i) x[i] = float((i * 2654435761u) % 1000) / 1000.0f - 0.5f;
    ad::Tape<float> tape;
    auto step_lin = [&] {
      tape.clear();
      auto y = lin.forward(tape.input(x.data(), {rows, n}, true));
      tape.backward(y, seed.data());
    };
    auto step_elin = [&] {
      tape.clear();
      auto y = elin.forward(tape.input(x.data(), {rows, n}, true));
      tape.backward(y, seed.data());
    };
    auto stack_lin = [&] {
      tape.clear();
      auto h = tape.input(x.data(), {rows, n}, true);
      for (int l = 0; l < 3; ++l) h = lin.forward(h, ad::Act::kSiLU);
      tape.backward(h, seed.data());
    };
    auto stack_elin = [&] {
      tape.clear();
      auto h = tape.input(x.data(), {rows, n}, true);
      for (int l = 0; l < 3; ++l) h = eact.forward(elin.forward(h));
      tape.backward(h, seed.data());
    };
    const double a = median_ms(step_lin, reps), b = median_ms(step_elin, reps);
    const double c = median_ms(stack_lin, reps), d = median_ms(stack_elin, reps);
    std::printf("| %d | %.3f | %.3f | %.2f | %.3f | %.3f | %.2f | %.2f |\n", n, a, b, b / a, c, d,
                d / c, double(elin.macs_per_row()) / (double(n) * n));
    std::fflush(stdout);
  }
  return 0;
}
