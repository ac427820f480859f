// Wilson intervals and the exact McNemar test against values computed by hand.
#include "common/stats.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <vector>

namespace st = symflow::stats;

TEST(Stats, WilsonIntervalMatchesTheFormula) {
  // 7 of 10 at z = 1.96: centre 0.64449, half 0.24772.
  auto [lo, hi] = st::wilson_interval(7, 10);
  EXPECT_NEAR(lo, 0.396778, 1e-6);
  EXPECT_NEAR(hi, 0.892209, 1e-6);
  // 0 of 50: the lower end is 0, the upper z^2 / (n + z^2) = 0.071348.
  auto [lo0, hi0] = st::wilson_interval(0, 50);
  EXPECT_DOUBLE_EQ(lo0, 0.0);
  EXPECT_NEAR(hi0, 0.0713476, 1e-6);
  auto [lo1, hi1] = st::wilson_interval(50, 50);  // the mirror image of 0 of 50
  EXPECT_NEAR(lo1, 1 - 0.0713476, 1e-6);
  EXPECT_DOUBLE_EQ(hi1, 1.0);
  EXPECT_THROW(st::wilson_interval(11, 10), std::invalid_argument);
  EXPECT_THROW(st::wilson_interval(-1, 10), std::invalid_argument);
}

TEST(Stats, ExactMcNemarIsTheTwoSidedBinomialTestOfTheDiscordantPairs) {
  EXPECT_DOUBLE_EQ(st::mcnemar_exact_p(0, 0), 1.0);
  EXPECT_NEAR(st::mcnemar_exact_p(0, 5), 2.0 / 32, 1e-12);      // 2 * 0.5^5
  EXPECT_NEAR(st::mcnemar_exact_p(9, 1), 22.0 / 1024, 1e-12);   // 2 * (1 + 10) / 2^10
  EXPECT_NEAR(st::mcnemar_exact_p(1, 9), 22.0 / 1024, 1e-12);   // symmetric in b and c
  EXPECT_NEAR(st::mcnemar_exact_p(3, 3), 1.0, 1e-12);           // capped at 1
  // 0 of 1000 discordant pairs against 1000: far below any double's resolution but not NaN.
  const double tiny = st::mcnemar_exact_p(0, 1000);
  EXPECT_GE(tiny, 0.0);
  EXPECT_LT(tiny, 1e-200);
  // 20 against 30: 2 P[X <= 20], X ~ B(50, 1/2) = 0.20263 (binomial table).
  EXPECT_NEAR(st::mcnemar_exact_p(20, 30), 0.2026, 1e-4);
  EXPECT_THROW(st::mcnemar_exact_p(-1, 3), std::invalid_argument);
}

TEST(Stats, PairedCountsEveryCombination) {
  const std::vector<uint8_t> a = {1, 1, 0, 0, 1, 0}, b = {1, 0, 1, 0, 1, 0};
  const st::Paired p = st::paired(a, b);
  EXPECT_EQ(p.n, 6);
  EXPECT_EQ(p.both, 2);
  EXPECT_EQ(p.only_a, 1);
  EXPECT_EQ(p.only_b, 1);
  EXPECT_EQ(p.neither, 2);
  EXPECT_EQ(p.agree(), 4);
  EXPECT_THROW(st::paired(a, {1, 0}), std::invalid_argument);
}

TEST(Stats, WilcoxonSignedRankNormalApproximation) {
  // Fisher's 15 paired differences (Darwin's plants): W- = 10 + 14 = 24, mean 60, variance 310;
  // z = (24 - 60 + 1/2) / sqrt(310) = -2.0163, two-sided p = 0.043772 (0.040888 without the
  // continuity correction).
  const std::vector<double> d = {6, 8, 14, 16, 23, 24, 28, 29, 41, -48, 49, 56, 60, -67, 75};
  const std::vector<double> zero(d.size(), 0.0);
  EXPECT_NEAR(st::wilcoxon_signed_rank_p(d, zero), 0.0437723, 1e-6);
  EXPECT_NEAR(st::wilcoxon_signed_rank_p(zero, d), 0.0437723, 1e-6);  // two-sided
  // Ties: differences 1, 1, 1, -2, 3, 3 -> ranks 2, 2, 2, 4, 5.5, 5.5; W+ = 17, mean 10.5,
  // variance 22.75 - (24 + 6) / 48 = 22.125; z = (17 - 10.5 - 1/2) / sqrt(22.125) = 1.27559,
  // p = 0.202102.
  const std::vector<double> a = {1, 1, 1, 0, 3, 3, 5}, b = {0, 0, 0, 2, 0, 0, 5};
  EXPECT_NEAR(st::wilcoxon_signed_rank_p(a, b), 0.202102, 1e-6);
  EXPECT_DOUBLE_EQ(st::wilcoxon_signed_rank_p(a, a), 1.0);  // no non-zero difference
  EXPECT_THROW(st::wilcoxon_signed_rank_p(a, {1.0}), std::invalid_argument);
  EXPECT_THROW(st::wilcoxon_signed_rank_p({1.0, NAN}, {0.0, 0.0}), std::invalid_argument);
}
