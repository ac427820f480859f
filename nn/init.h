// Seeded initialisers. Draws come from the portable generator of common/rng.h (std::mt19937_64
// with the uniform and normal draws computed by hand rather than with std::*_distribution, whose
// algorithms differ between standard libraries), so the same seed gives the same weights on every
// platform. nn::Rng, nn::uniform01 and nn::standard_normal are those of common/rng.h.
#pragma once

#include <cmath>
#include <cstdint>

#include "autodiff/tensor.h"
#include "common/rng.h"

namespace symflow::nn {

using symflow::Rng;
using symflow::standard_normal;
using symflow::uniform01;

template <class T>
void init_uniform(ad::Tensor<T>& t, double lo, double hi, Rng& rng) {
  for (int64_t i = 0; i < t.numel(); ++i) t[i] = static_cast<T>(lo + (hi - lo) * uniform01(rng));
}

template <class T>
void init_normal(ad::Tensor<T>& t, double mean, double stddev, Rng& rng) {
  for (int64_t i = 0; i < t.numel(); ++i)
    t[i] = static_cast<T>(mean + stddev * standard_normal(rng));
}

// Glorot/Xavier: U(-a, a) with a = gain sqrt(6 / (fan_in + fan_out)).
template <class T>
void init_xavier_uniform(ad::Tensor<T>& t, int64_t fan_in, int64_t fan_out, Rng& rng,
                         double gain = 1.0) {
  const double a = gain * std::sqrt(6.0 / static_cast<double>(fan_in + fan_out));
  init_uniform(t, -a, a, rng);
}

// Glorot/Xavier normal: N(0, std^2) with std = gain sqrt(2 / (fan_in + fan_out)).
template <class T>
void init_xavier_normal(ad::Tensor<T>& t, int64_t fan_in, int64_t fan_out, Rng& rng,
                        double gain = 1.0) {
  init_normal(t, 0.0, gain * std::sqrt(2.0 / static_cast<double>(fan_in + fan_out)), rng);
}

// He/Kaiming uniform: U(-a, a) with a = gain sqrt(3 / fan_in). gain = sqrt(2) for ReLU;
// gain = sqrt(1/3) gives PyTorch's nn.Linear default (kaiming_uniform_ with a = sqrt(5)),
// i.e. U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
template <class T>
void init_kaiming_uniform(ad::Tensor<T>& t, int64_t fan_in, Rng& rng,
                          double gain = std::sqrt(2.0)) {
  const double a = gain * std::sqrt(3.0 / static_cast<double>(fan_in));
  init_uniform(t, -a, a, rng);
}

// He/Kaiming normal: N(0, std^2) with std = gain / sqrt(fan_in).
template <class T>
void init_kaiming_normal(ad::Tensor<T>& t, int64_t fan_in, Rng& rng, double gain = std::sqrt(2.0)) {
  init_normal(t, 0.0, gain / std::sqrt(static_cast<double>(fan_in)), rng);
}

}  // namespace symflow::nn
