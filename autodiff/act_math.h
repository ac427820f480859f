// Internal: activation functions and their derivatives, shared by linear() and activation().
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <type_traits>

#include "autodiff/tape.h"

namespace symflow::ad::detail {

template <Act A>
using ActTag = std::integral_constant<Act, A>;

// Calls f(ActTag<a>{}) so kernels are compiled once per activation (no switch per element).
template <class F>
inline void dispatch_act(Act a, F&& f) {
  switch (a) {
    case Act::kNone:
      f(ActTag<Act::kNone>{});
      return;
    case Act::kReLU:
      f(ActTag<Act::kReLU>{});
      return;
    case Act::kSiLU:
      f(ActTag<Act::kSiLU>{});
      return;
    case Act::kGELU:
      f(ActTag<Act::kGELU>{});
      return;
    case Act::kGELUErf:
      f(ActTag<Act::kGELUErf>{});
      return;
    case Act::kTanh:
      f(ActTag<Act::kTanh>{});
      return;
    case Act::kSigmoid:
      f(ActTag<Act::kSigmoid>{});
      return;
    case Act::kMish:
      f(ActTag<Act::kMish>{});
      return;
  }
}

// Whether the derivative needs the pre-activation z (otherwise it is a function of y).
constexpr bool act_needs_input(Act a) {
  return a == Act::kSiLU || a == Act::kGELU || a == Act::kGELUErf || a == Act::kMish;
}

// ---- Float kernels that vectorise -----------------------------------------------------------
// glibc's expf/tanhf/erff are scalar calls (GCC only vectorises them under -ffast-math, which the
// project forbids), and in the fused linear layers they dominated the step. These are
// branch-free polynomial versions the compiler turns into SIMD code. Accuracy (tested against
// double in precision_test): exp within 2 ulp; tanh, erf within ~2e-7 absolute.

// e^x for float, with std::exp's limits: NaN for NaN, +inf above ln(FLT_MAX) ~ 88.72 (and for
// +inf), subnormal results down to ~ -103.97 and 0 below (and for -inf). Branch-free: the
// limits are selects, so the loops that call it still vectorise.
inline float fast_exp(float x) {
  // Clamp first, in an order that also replaces NaN (both comparisons are false for NaN), so the
  // integer conversion below only ever sees n in [-150, 128].
  float xc = x > -104.0f ? x : -104.0f;
  xc = xc < 89.0f ? xc : 89.0f;
  // x = n ln2 + r, |r| <= ln2 / 2; n by round-to-nearest with the 1.5 * 2^23 trick.
  const float kMagic = 12582912.0f;
  const float n = (xc * 1.44269504088896341f + kMagic) - kMagic;
  const float r = (xc - n * 0.693359375f) + n * 2.12194440e-4f;
  // Cephes expf polynomial.
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  p = p * r * r + r + 1.0f;
  // 2^n as two normal factors 2^n1 2^n2 (n1 = n / 2 rounded toward zero, n2 = n - n1, both in
  // [-75, 64]): p 2^n1 2^n2 rounds once into the subnormal range below 2^-126 and overflows to
  // +inf above FLT_MAX, as std::exp does.
  const int32_t ni = static_cast<int32_t>(n);
  const int32_t n1 = ni / 2, n2 = ni - n1;
  const int32_t bits1 = (n1 + 127) << 23, bits2 = (n2 + 127) << 23;
  float scale1, scale2;
  std::memcpy(&scale1, &bits1, sizeof(scale1));
  std::memcpy(&scale2, &bits2, sizeof(scale2));
  const float y = (p * scale1) * scale2;
  return x == x ? y : x;  // NaN in, NaN out
}

// tanh for float: an odd Taylor polynomial for |x| < 0.25 (error < 3e-9), 1 - 2 / (e^{2|x|} + 1)
// above (absolute error ~1 ulp of 1, relative < 6e-7 since tanh >= 0.245 there).
inline float fast_tanh(float x) {
  const float ax = std::abs(x);
  const float x2 = x * x;
  const float small =
      x * (1.0f + x2 * (-1.0f / 3 + x2 * (2.0f / 15 + x2 * (-17.0f / 315 + x2 * (62.0f / 2835)))));
  const float big = 1.0f - 2.0f / (fast_exp(2.0f * ax) + 1.0f);
  const float sbig = x < 0 ? -big : big;
  return ax < 0.25f ? small : sbig;
}

// erf for float: Abramowitz & Stegun 7.1.26 (absolute error < 1.5e-7).
inline float fast_erf(float x) {
  const float ax = std::abs(x);
  const float t = 1.0f / (1.0f + 0.3275911f * ax);
  const float poly =
      t * (0.254829592f +
           t * (-0.284496736f + t * (1.421413741f + t * (-1.453152027f + t * 1.061405429f))));
  const float y = 1.0f - poly * fast_exp(-ax * ax);
  return x < 0 ? -y : y;
}

template <class T>
inline T exp_of(T x) {
  if constexpr (std::is_same_v<T, float>)
    return fast_exp(x);
  else
    return std::exp(x);
}
template <class T>
inline T tanh_of(T x) {
  if constexpr (std::is_same_v<T, float>)
    return fast_tanh(x);
  else
    return std::tanh(x);
}
template <class T>
inline T erf_of(T x) {
  if constexpr (std::is_same_v<T, float>)
    return fast_erf(x);
  else
    return std::erf(x);
}

template <class T>
inline T sigmoid_of(T z) {
  if constexpr (std::is_same_v<T, float>) {
    // e^{-z} = +inf for z < -88.7 gives 1 / inf = 0, the limit (and NaN stays NaN).
    return 1.0f / (1.0f + fast_exp(-z));
  } else {
    // Stable for both signs.
    if (z >= T(0)) return T(1) / (T(1) + std::exp(-z));
    const T e = std::exp(z);
    return e / (T(1) + e);
  }
}

// tanh(softplus(z)) = w (w + 2) / (w (w + 2) + 2) with w = e^z (no log needed); 1 above z = 20
// (where it equals 1 in double to 1e-17).
template <class T>
inline T tanh_softplus(T z) {
  const T w = exp_of(std::min(z, T(20)));
  const T a = w * (w + T(2));
  return a / (a + T(2));
}

constexpr double kSqrt2OverPi = 0.79788456080286535588;  // sqrt(2 / pi)
constexpr double kGeluC = 0.044715;
constexpr double kInvSqrt2 = 0.70710678118654752440;
constexpr double kInvSqrt2Pi = 0.39894228040143267794;  // 1 / sqrt(2 pi)

// y = act(z).
template <Act A, class T>
inline T act_forward(T z) {
  if constexpr (A == Act::kNone) {
    return z;
  } else if constexpr (A == Act::kReLU) {
    return z > T(0) ? z : T(0);
  } else if constexpr (A == Act::kSiLU) {
    return z * sigmoid_of(z);
  } else if constexpr (A == Act::kGELU) {
    const T u = T(kSqrt2OverPi) * (z + T(kGeluC) * z * z * z);
    return T(0.5) * z * (T(1) + tanh_of(u));
  } else if constexpr (A == Act::kGELUErf) {
    return T(0.5) * z * (T(1) + erf_of(z * T(kInvSqrt2)));
  } else if constexpr (A == Act::kTanh) {
    return tanh_of(z);
  } else if constexpr (A == Act::kSigmoid) {
    return sigmoid_of(z);
  } else {  // kMish
    return z * tanh_softplus(z);
  }
}

// dy/dz given z (pre-activation; only read when act_needs_input) and y = act(z).
// Derivations: docs/derivations.md.
template <Act A, class T>
inline T act_derivative(T z, T y) {
  if constexpr (A == Act::kNone) {
    return T(1);
  } else if constexpr (A == Act::kReLU) {
    return y > T(0) ? T(1) : T(0);
  } else if constexpr (A == Act::kSiLU) {
    // y = z s, s = sigmoid(z): y' = s (1 + z (1 - s)).
    const T s = sigmoid_of(z);
    return s * (T(1) + z * (T(1) - s));
  } else if constexpr (A == Act::kGELU) {
    // y = 0.5 z (1 + t), t = tanh(u), u = c (z + a z^3):
    // y' = 0.5 (1 + t) + 0.5 z (1 - t^2) c (1 + 3 a z^2).
    const T z2 = z * z;
    const T t = tanh_of(T(kSqrt2OverPi) * (z + T(kGeluC) * z2 * z));
    return T(0.5) * (T(1) + t) +
           T(0.5) * z * (T(1) - t * t) * T(kSqrt2OverPi) * (T(1) + T(3 * kGeluC) * z2);
  } else if constexpr (A == Act::kGELUErf) {
    // y = z Phi(z): y' = Phi(z) + z phi(z).
    return T(0.5) * (T(1) + erf_of(z * T(kInvSqrt2))) +
           z * T(kInvSqrt2Pi) * exp_of(T(-0.5) * z * z);
  } else if constexpr (A == Act::kTanh) {
    return T(1) - y * y;
  } else if constexpr (A == Act::kSigmoid) {
    return y * (T(1) - y);
  } else {  // kMish
    // y = z t, t = tanh(softplus(z)): y' = t + z (1 - t^2) sigmoid(z).
    const T t = tanh_softplus(z);
    return t + z * (T(1) - t * t) * sigmoid_of(z);
  }
}

// y = act(z), and dy/dz into d: the values of act_forward and act_derivative, sharing the work
// of the activations whose derivative needs the pre-activation (GELU's tanh, SiLU's sigmoid).
// For layers that keep the derivative for backward instead of recomputing it there.
template <Act A, class T>
inline T act_forward_derivative(T z, T& d) {
  if constexpr (A == Act::kSiLU) {
    const T s = sigmoid_of(z);
    d = s * (T(1) + z * (T(1) - s));
    return z * s;
  } else if constexpr (A == Act::kGELU && std::is_same_v<T, float>) {
    // 0.5 (1 + tanh u) = s = 1 / (1 + e), e = e^{-2u}, and 0.5 (1 - tanh^2 u) = 2 s (1 - s) with
    // 1 - s = e s (no cancellation): one exp and one division, no tanh polynomial and selects.
    // -2u is clamped at 80 (s ~ 1.8e-35 stays normal, e s ~ 1; tanh u is -1 in float there).
    const T z2 = z * z;
    const T u = T(kSqrt2OverPi) * (z + T(kGeluC) * z2 * z);
    const T e = exp_of(std::min(T(-2) * u, T(80)));
    const T s = T(1) / (T(1) + e);
    d = s + T(2) * z * s * (e * s) * T(kSqrt2OverPi) * (T(1) + T(3 * kGeluC) * z2);
    return z * s;
  } else if constexpr (A == Act::kGELU) {
    const T z2 = z * z;
    const T t = tanh_of(T(kSqrt2OverPi) * (z + T(kGeluC) * z2 * z));
    d = T(0.5) * (T(1) + t) +
        T(0.5) * z * (T(1) - t * t) * T(kSqrt2OverPi) * (T(1) + T(3 * kGeluC) * z2);
    return T(0.5) * z * (T(1) + t);
  } else {
    const T y = act_forward<A>(z);
    d = act_derivative<A>(z, y);
    return y;
  }
}

}  // namespace symflow::ad::detail
