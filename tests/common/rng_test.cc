#include "common/rng.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <stdexcept>
#include <vector>

namespace {

// The values below were produced by this code; they fix the draws on every platform (a change of
// algorithm, or a standard library distribution slipping in, fails here).

TEST(Rng, EngineIsTheStandardOne) {
  symflow::Rng rng;  // default seed 5489
  for (int i = 0; i < 9999; ++i) rng();
  EXPECT_EQ(rng(), 9981545732273789042ull);  // required by the C++ standard for mt19937_64
}

TEST(Rng, GoldenDraws) {
  symflow::Rng rng(42);
  EXPECT_EQ(symflow::uniform01(rng), 0.75515553295453897);
  // lo + (hi - lo) u may be contracted to one fused multiply-add: equal to within an ulp or two.
  EXPECT_DOUBLE_EQ(symflow::uniform(rng, -2.0, 3.0), 1.1951569692734871);
  // Box-Muller uses log and cos: equal to the last bit with glibc, allow an ulp or two elsewhere.
  EXPECT_NEAR(symflow::standard_normal(rng), 1.0945198485006107, 1e-15);
  EXPECT_EQ(symflow::uniform_int(rng, 10), 1u);
  std::vector<int> v(10);
  std::iota(v.begin(), v.end(), 0);
  symflow::shuffle(v.begin(), v.end(), rng);
  EXPECT_EQ(v, (std::vector<int>{5, 3, 6, 2, 7, 1, 9, 0, 4, 8}));
}

TEST(Rng, DrawsConsumeAFixedNumberOfOutputs) {
  symflow::Rng a(7), b(7);
  symflow::uniform01(a);
  symflow::uniform(a, 1.0, 2.0);
  symflow::standard_normal(a);
  symflow::normal(a, 3.0, 0.5);
  symflow::uniform_int(a, 1000);
  b.discard(1 + 1 + 2 + 2 + 1);
  EXPECT_EQ(a(), b());
}

TEST(Rng, UniformStaysInRange) {
  symflow::Rng rng(1);
  double lo = 1.0, hi = 0.0, sum = 0.0;
  for (int i = 0; i < 100000; ++i) {
    const double x = symflow::uniform(rng, -0.04, 0.04);
    lo = std::min(lo, x);
    hi = std::max(hi, x);
    sum += x;
  }
  EXPECT_GE(lo, -0.04);
  EXPECT_LE(hi, 0.04);
  EXPECT_LT(lo, -0.0399);
  EXPECT_GT(hi, 0.0399);
  EXPECT_NEAR(sum / 100000, 0.0, 0.04 * 0.01);  // sd of the mean: 0.04 / sqrt(3e5) = 7e-5
}

TEST(Rng, NormalHasUnitVariance) {
  symflow::Rng rng(2);
  double s1 = 0, s2 = 0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double x = symflow::standard_normal(rng);
    s1 += x;
    s2 += x * x;
  }
  EXPECT_NEAR(s1 / n, 0.0, 0.01);   // sd of the mean 0.0022
  EXPECT_NEAR(s2 / n, 1.0, 0.015);  // sd of the variance estimate 0.0032
}

TEST(Rng, UniformIntIsUnbiasedAndInRange) {
  symflow::Rng rng(3);
  // n = 3 * 2^62: without the rejection, r % n would hit [0, 2^62) twice as often as the rest.
  const uint64_t big = 3ull << 62;
  int low = 0;
  const int draws = 30000;
  for (int i = 0; i < draws; ++i) {
    const uint64_t x = symflow::uniform_int(rng, big);
    ASSERT_LT(x, big);
    low += x < (1ull << 62);
  }
  EXPECT_NEAR(double(low) / draws, 1.0 / 3.0, 0.015);  // biased: 1/2; sd 0.0027
  // Every value of a small range, equally often (chi-square, 5 degrees of freedom).
  std::vector<int> count(6, 0);
  for (int i = 0; i < 60000; ++i) ++count[symflow::uniform_int(rng, 6)];
  double chi2 = 0;
  for (int c : count) chi2 += (c - 10000.0) * (c - 10000.0) / 10000.0;
  EXPECT_LT(chi2, 20.5);  // p = 0.001
  EXPECT_EQ(symflow::uniform_int(rng, 1), 0u);
  EXPECT_THROW(symflow::uniform_int(rng, 0), std::invalid_argument);
}

TEST(Rng, ShuffleIsAPermutationAndUsesEveryPosition) {
  symflow::Rng rng(4);
  std::vector<int> first_of(5, 0);
  for (int t = 0; t < 5000; ++t) {
    std::vector<int> v{0, 1, 2, 3, 4};
    symflow::shuffle(v.begin(), v.end(), rng);
    std::vector<int> s = v;
    std::sort(s.begin(), s.end());
    ASSERT_EQ(s, (std::vector<int>{0, 1, 2, 3, 4}));
    ++first_of[v[0]];
  }
  for (int c : first_of) EXPECT_NEAR(c, 1000, 150);  // sd 28
  std::vector<int> empty, one{9};
  symflow::shuffle(empty.begin(), empty.end(), rng);
  symflow::shuffle(one.begin(), one.end(), rng);
  EXPECT_EQ(one, std::vector<int>{9});
}

}  // namespace
