// Internal: activation functions and their derivatives, shared by linear() and activation().
#pragma once

#include <cmath>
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

template <class T>
inline T sigmoid_of(T z) {
  // Stable for both signs.
  if (z >= T(0)) {
    const T e = std::exp(-z);
    return T(1) / (T(1) + e);
  }
  const T e = std::exp(z);
  return e / (T(1) + e);
}

template <class T>
inline T softplus_of(T z) {
  // log(1 + e^z) = max(z, 0) + log1p(e^-|z|).
  return std::max(z, T(0)) + std::log1p(std::exp(-std::abs(z)));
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
    return T(0.5) * z * (T(1) + std::tanh(u));
  } else if constexpr (A == Act::kGELUErf) {
    return T(0.5) * z * (T(1) + std::erf(z * T(kInvSqrt2)));
  } else if constexpr (A == Act::kTanh) {
    return std::tanh(z);
  } else if constexpr (A == Act::kSigmoid) {
    return sigmoid_of(z);
  } else {  // kMish
    return z * std::tanh(softplus_of(z));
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
    const T t = std::tanh(T(kSqrt2OverPi) * (z + T(kGeluC) * z2 * z));
    return T(0.5) * (T(1) + t) +
           T(0.5) * z * (T(1) - t * t) * T(kSqrt2OverPi) * (T(1) + T(3 * kGeluC) * z2);
  } else if constexpr (A == Act::kGELUErf) {
    // y = z Phi(z): y' = Phi(z) + z phi(z).
    return T(0.5) * (T(1) + std::erf(z * T(kInvSqrt2))) +
           z * T(kInvSqrt2Pi) * std::exp(T(-0.5) * z * z);
  } else if constexpr (A == Act::kTanh) {
    return T(1) - y * y;
  } else if constexpr (A == Act::kSigmoid) {
    return y * (T(1) - y);
  } else {  // kMish
    // y = z t, t = tanh(softplus(z)): y' = t + z (1 - t^2) sigmoid(z).
    const T t = std::tanh(softplus_of(z));
    return t + z * (T(1) - t * t) * sigmoid_of(z);
  }
}

}  // namespace symflow::ad::detail
