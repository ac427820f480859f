// Gradient checking: analytic gradients from Tape<double>::backward against central finite
// differences.
//
// Usage (a gradient check of a small module):
//   Param<double> W("W", {4, 3}), b("b", {4});
//   randomize(W, /*seed=*/1);
//   randomize(b, /*seed=*/2);
//   Tensor<double> x({5, 3});  ... fill x ...
//   GradCheckResult r = gradcheck(
//       [&](Tape<double>& t) {
//         Var<double> y = linear(t.input(x), t.param(W), t.param(b), Act::kSiLU);
//         return sum(square(y));
//       },
//       {&W, &b});
//   EXPECT_TRUE(r.passed()) << r.summary();
//
// To check the gradient with respect to an input tensor, hold it in a Param and record it with
// tape.param(). The loss function must be deterministic and record a scalar; it is called
// 1 + 2 * (number of checked entries) times, each time on a cleared tape.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "autodiff/tape.h"

namespace symflow::ad {

struct GradCheckOptions {
  // Central-difference step: entry x is perturbed by +-step * max(1, |x|).
  double step = 1e-6;
  // An entry passes when |analytic - numeric| <= abs_tol + rel_tol * |numeric|.
  double abs_tol = 1e-6;
  double rel_tol = 1e-5;
  // Analytic entries with |g| above this count as non-zero.
  double nonzero_threshold = 1e-10;
  // Entries checked per parameter: 0 = all; otherwise this many, chosen deterministically from
  // `seed` (always including the first and last entry).
  int64_t max_entries_per_param = 0;
  uint64_t seed = 0;
};

struct GradCheckResult {
  bool within_tolerance = true;     // every checked entry passed
  bool any_nonzero = false;         // some analytic gradient entry is non-zero
  std::vector<bool> param_nonzero;  // per parameter: some analytic entry is non-zero
  double max_abs_error = 0;         // max |analytic - numeric|
  double max_rel_error = 0;  // max |a - n| / max(|a|, |n|) over entries with max(|a|,|n|) > 1e-6
  int64_t entries_checked = 0;
  int64_t entries_failed = 0;
  std::string worst;  // the entry with the largest error relative to its tolerance

  // Within tolerance, and every parameter received a non-zero gradient.
  bool passed() const;
  std::string summary() const;
};

using LossFn = std::function<Var<double>(Tape<double>&)>;

GradCheckResult gradcheck(const LossFn& loss, const std::vector<Param<double>*>& params,
                          const GradCheckOptions& options = {});

// Fills p.value with values uniform in [lo, hi) from a fixed seed (and zeroes p.grad).
void randomize(Param<double>& p, uint64_t seed, double lo = -1.0, double hi = 1.0);
// Fills t with values uniform in [lo, hi) from a fixed seed.
template <class T>
void randomize(Tensor<T>& t, uint64_t seed, double lo = -1.0, double hi = 1.0);

}  // namespace symflow::ad
