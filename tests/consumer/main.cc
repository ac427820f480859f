// A user's program against the installed symflow: a small MLP's forward pass on the tape against
// the same network evaluated by hand in double precision, and an HDF5 demonstration file written
// and read back. Exits 0 only if both agree.
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "autodiff/ops.h"
#include "flowmatch/dataset.h"
#include "nn/layers.h"

namespace ad = symflow::ad;
namespace fm = symflow::fm;
namespace nn = symflow::nn;

namespace {

double silu(double x) { return x / (1.0 + std::exp(-x)); }

// y = W x + b for one row, in double.
std::vector<double> affine(nn::Linear<float>& l, const std::vector<double>& x) {
  const int64_t in = l.in_features(), out = l.out_features();
  std::vector<double> y(out, 0.0);
  for (int64_t o = 0; o < out; ++o) {
    double s = l.bias() ? l.bias()->value[o] : 0.0;
    for (int64_t i = 0; i < in; ++i) s += double(l.weight().value[o * in + i]) * x[i];
    y[o] = s;
  }
  return y;
}

int check_mlp() {
  nn::Rng rng(7);
  nn::MLP<float> mlp({4, 16, 3}, rng);  // SiLU between the layers, none after the last
  const int64_t rows = 5;
  ad::Tensor<float> x(ad::Shape({rows, 4}));
  for (int64_t k = 0; k < x.numel(); ++k) x[k] = 0.25f * float(k % 7) - 0.6f;

  ad::Tape<float> tape;
  ad::Var<float> y = mlp.forward(tape.input(x));
  if (y.shape() != ad::Shape({rows, 3})) {
    std::fprintf(stderr, "consumer: MLP output shape %s, expected (5, 3)\n",
                 y.shape().str().c_str());
    return 1;
  }
  const float* got = tape.value(y);
  double max_err = 0.0, max_abs = 0.0;
  for (int64_t r = 0; r < rows; ++r) {
    std::vector<double> h(x.data() + r * 4, x.data() + r * 4 + 4);
    h = affine(mlp.layer(0), h);
    for (double& v : h) v = silu(v);
    h = affine(mlp.layer(1), h);
    for (int64_t o = 0; o < 3; ++o) {
      max_err = std::max(max_err, std::abs(double(got[r * 3 + o]) - h[o]));
      max_abs = std::max(max_abs, std::abs(h[o]));
    }
  }
  std::printf("consumer: MLP forward, max |tape - reference| = %.3g (max |y| = %.3g)\n", max_err,
              max_abs);
  if (!(max_abs > 1e-3) || !(max_err < 1e-5 * (1.0 + max_abs))) {
    std::fprintf(stderr, "consumer: MLP forward disagrees with the reference\n");
    return 1;
  }
  return 0;
}

int check_dataset() {
  fm::DemoDataset ds;
  ds.task = "consumer";
  ds.variant = "default";
  ds.obs_names = {"a", "b"};
  ds.act_names = {"u"};
  ds.obs_reflection = {{1, 0}, {1, 1}};
  ds.act_reflection = {{0}, {-1}};
  fm::Episode e;
  e.length = 3;
  e.seed = 42;
  e.success = true;
  e.obs = {0.5f, -0.5f, 1.0f, -1.0f, 1.5f, -1.5f};
  e.actions = {0.25f, 0.5f, 0.75f};
  ds.episodes.push_back(e);

  const std::filesystem::path path = std::filesystem::temp_directory_path() /
                                     ("symflow_consumer_" + std::to_string(::getpid()) + ".h5");
  fm::write_dataset(ds, path.string());
  const fm::DemoDataset back = fm::load_dataset(path.string());
  std::filesystem::remove(path);
  const bool same = back.task == ds.task && back.obs_names == ds.obs_names &&
                    back.act_reflection == ds.act_reflection && back.episodes.size() == 1 &&
                    back.episodes[0].obs == e.obs && back.episodes[0].actions == e.actions &&
                    back.episodes[0].seed == 42 && back.episodes[0].success;
  std::printf("consumer: HDF5 dataset round trip %s\n", same ? "identical" : "DIFFERS");
  return same ? 0 : 1;
}

}  // namespace

int main() {
  try {
    const int failures = check_mlp() + check_dataset();
    std::printf("consumer: %s\n", failures ? "FAILED" : "ok");
    return failures ? 1 : 0;
  } catch (const std::exception& ex) {
    std::fprintf(stderr, "consumer: %s\n", ex.what());
    return 1;
  }
}
