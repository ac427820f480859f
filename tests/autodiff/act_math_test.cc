// The vectorised float kernels of autodiff/act_math.h at the limits of their range: fast_exp
// against std::exp for NaN, infinities, overflow, the subnormal range and underflow, and the
// activations built on it for non-finite and huge inputs.
#include "autodiff/act_math.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

namespace symflow::ad::detail {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Distance in units in the last place between two non-negative floats (0, subnormals, normals
// and +inf are consecutive in their bit patterns).
int64_t ulp_distance(float a, float b) {
  int32_t ia, ib;
  std::memcpy(&ia, &a, sizeof(a));
  std::memcpy(&ib, &b, sizeof(b));
  return std::abs(int64_t(ia) - int64_t(ib));
}

// e^x correctly rounded to float (double has 29 more bits than the result needs).
float reference_exp(float x) { return static_cast<float>(std::exp(double(x))); }

TEST(FastExp, NaNGivesNaN) {
  EXPECT_TRUE(std::isnan(fast_exp(kNaN)));
  EXPECT_TRUE(std::isnan(fast_exp(-kNaN)));
}

TEST(FastExp, InfinitiesAndHugeInputsGiveTheLimitsOfStdExp) {
  for (float x : {kInf, 1e30f, 1000.0f, 89.0f, 88.8f}) {
    EXPECT_EQ(fast_exp(x), kInf) << "x = " << x;
    EXPECT_EQ(std::exp(x), kInf) << "x = " << x;
  }
  for (float x : {-kInf, -1e30f, -1000.0f, -104.0f}) {
    EXPECT_EQ(fast_exp(x), 0.0f) << "x = " << x;
    EXPECT_EQ(std::exp(x), 0.0f) << "x = " << x;
  }
  EXPECT_EQ(fast_exp(0.0f), 1.0f);
}

TEST(FastExp, WithinTwoUlpOfStdExpFromUnderflowToOverflow) {
  // Every 1/256 from -110 to 100: zero, the subnormal results below e^-87.3, normal results,
  // the largest finite results and the overflow to +inf.
  int64_t worst = 0;
  float worst_x = 0;
  int subnormal = 0;
  for (int i = -110 * 256; i <= 100 * 256; ++i) {
    const float x = float(i) / 256.0f;
    const float want = reference_exp(x), got = fast_exp(x);
    ASSERT_FALSE(std::isnan(got)) << "x = " << x;
    const int64_t d = ulp_distance(got, want);
    if (d > worst) worst = d, worst_x = x;
    if (want > 0 && want < std::numeric_limits<float>::min()) ++subnormal;
  }
  EXPECT_LE(worst, 2) << "worst at x = " << worst_x << ": " << fast_exp(worst_x) << " vs "
                      << reference_exp(worst_x);
  EXPECT_GT(subnormal, 1000);  // the sweep really went through the subnormal range
  // Around the overflow threshold ln(FLT_MAX) = 88.7228391.
  EXPECT_TRUE(std::isfinite(fast_exp(88.72f)));
  EXPECT_EQ(fast_exp(88.73f), kInf);
}

TEST(Activations, NonFiniteAndHugeInputsGiveTheLimits) {
  // tanh, erf and sigmoid saturate instead of turning into NaN.
  for (float x : {kInf, 1e30f, 500.0f}) {
    EXPECT_EQ(fast_tanh(x), 1.0f) << x;
    EXPECT_EQ(fast_tanh(-x), -1.0f) << x;
    EXPECT_EQ(fast_erf(x), 1.0f) << x;
    EXPECT_EQ(fast_erf(-x), -1.0f) << x;
    EXPECT_EQ(sigmoid_of(x), 1.0f) << x;
    EXPECT_EQ(sigmoid_of(-x), 0.0f) << x;
  }
  EXPECT_EQ((act_forward<Act::kSiLU, float>(-500.0f)), 0.0f);
  EXPECT_EQ((act_forward<Act::kSiLU, float>(500.0f)), 500.0f);
  EXPECT_EQ((act_forward<Act::kMish, float>(500.0f)), 500.0f);
  // NaN propagates through every activation built on fast_exp.
  EXPECT_TRUE(std::isnan(fast_tanh(kNaN)));
  EXPECT_TRUE(std::isnan(fast_erf(kNaN)));
  EXPECT_TRUE(std::isnan(sigmoid_of(kNaN)));
  EXPECT_TRUE(std::isnan((act_forward<Act::kGELU, float>(kNaN))));
  EXPECT_TRUE(std::isnan((act_forward<Act::kMish, float>(kNaN))));
  EXPECT_TRUE(std::isnan((act_derivative<Act::kGELUErf, float>(kNaN, kNaN))));
}

// act_forward_derivative (the fused c2_linear keeps the derivative from its forward) gives the
// values of act_forward and act_derivative, in float and double.
template <class T>
void expect_forward_derivative_agree(T tol) {
  for (Act a : {Act::kNone, Act::kReLU, Act::kSiLU, Act::kGELU, Act::kGELUErf, Act::kTanh,
                Act::kSigmoid, Act::kMish}) {
    dispatch_act(a, [&](auto tag) {
      constexpr Act A = decltype(tag)::value;
      for (int i = -400; i <= 400; ++i) {
        const T z = T(i) / T(40) + T(0.0123);
        T d = 0;
        const T y = act_forward_derivative<A>(z, d);
        const T y0 = act_forward<A>(z);
        EXPECT_NEAR(y, y0, tol * (1 + std::abs(y0))) << act_name(a) << " z = " << z;
        EXPECT_NEAR(d, (act_derivative<A>(z, y0)), tol) << act_name(a) << " z = " << z;
      }
    });
  }
}

TEST(ActForwardDerivative, AgreesWithActForwardAndActDerivative) {
  expect_forward_derivative_agree<float>(1e-6f);
  expect_forward_derivative_agree<double>(1e-14);
}

}  // namespace
}  // namespace symflow::ad::detail
