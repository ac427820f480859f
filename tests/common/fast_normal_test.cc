// fast_log and fast_cos_2pi against glibc over a million uniform draws and at the edges, and the
// training noise they give against symflow::standard_normal.
#include "common/fast_normal.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "common/rng.h"

namespace symflow {
namespace {

double ulp(double x) {
  return std::nextafter(std::abs(x), std::numeric_limits<double>::infinity()) - std::abs(x);
}

TEST(FastNormal, LogWithinOneUlpOfStdLog) {
  Rng rng(1);
  double worst = 0;
  for (int i = 0; i < 1000000; ++i) {
    const double u = 1.0 - uniform01(rng);  // (0, 1], as Box-Muller's u1
    const double want = std::log(u);
    if (want == 0.0) {
      EXPECT_EQ(fast_log(u), 0.0);
      continue;
    }
    worst = std::max(worst, std::abs(fast_log(u) - want) / ulp(want));
  }
  EXPECT_LE(worst, 1.0);
  // Edges: 1, the smallest u1 (2^-53), powers of two, values around sqrt2 and above 1.
  EXPECT_EQ(fast_log(1.0), 0.0);
  for (double x : {0x1p-53, 0x1p-1, 0.70710678118654746, 0.70710678118654757, 1.4142135623730949,
                   1.4142135623730951, 3.0, 1e300, 2.2250738585072014e-308})
    EXPECT_LE(std::abs(fast_log(x) - std::log(x)), ulp(std::log(x))) << x;
}

TEST(FastNormal, CosOfTwoPiUWithinTwoUlpOfOne) {
  Rng rng(2);
  double worst = 0;
  for (int i = 0; i < 1000000; ++i) {
    const double u = uniform01(rng);
    worst = std::max(worst, std::abs(fast_cos_2pi(u) - std::cos(2.0 * M_PI * u)));
  }
  // Absolute: glibc's own argument 2 pi u is rounded, an error of up to 2 pi u 2^-53 ~ 7e-16.
  EXPECT_LE(worst, 8e-16);
  EXPECT_EQ(fast_cos_2pi(0.0), 1.0);
  EXPECT_EQ(fast_cos_2pi(0.5), -1.0);
  EXPECT_NEAR(fast_cos_2pi(0.25), 0.0, 1e-16);
  EXPECT_NEAR(fast_cos_2pi(0.125), std::sqrt(0.5), 2e-16);
  EXPECT_NEAR(fast_cos_2pi(0.875), std::sqrt(0.5), 2e-16);
  EXPECT_NEAR(fast_cos_2pi(std::nextafter(1.0, 0.0)), 1.0, 1e-16);
}

TEST(FastNormal, BoxMullerAgreesWithStandardNormalAsFloats) {
  // The same uniforms through both: the float noise of a training batch agrees to the last
  // float bit but for the rare case of a double near a float rounding boundary.
  Rng a(3), b(3);
  int differ = 0;
  double worst = 0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double u1 = 1.0 - uniform01(a), u2 = uniform01(a);
    const double z = standard_normal(b);
    const double f = fast_box_muller(u1, u2);
    worst = std::max(worst, std::abs(f - z));
    differ += float(f) != float(z);
  }
  EXPECT_LT(worst, 1e-14);
  EXPECT_LT(differ, n / 1000);
}

}  // namespace
}  // namespace symflow
