// Hostile representation input: the syntax of rep_parser.h, group names, and the JSON of
// `symflow commutant --json` (rep_json.h). Every case is a std::invalid_argument with a message
// naming what was wrong, refused before anything large is built. (fuzz/rep_syntax_fuzz.cc and
// fuzz/rep_json_fuzz.cc search for more.)
#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

#include "equivariance/group.h"
#include "equivariance/rep_json.h"
#include "equivariance/rep_parser.h"

namespace symflow::eq {
namespace {

// The message of the std::invalid_argument that f throws; fails the test for any other outcome.
template <class F>
std::string invalid(F&& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not std::invalid_argument: " << e.what();
    return "";
  }
  ADD_FAILURE() << "no exception";
  return "";
}

TEST(RepSyntaxHostile, HugeMultiplicitiesAndIndicesAreClearErrors) {
  const GroupPtr G = dihedral(4);
  // Once std::stoi / std::stoul threw std::out_of_range with the message "stoi".
  EXPECT_NE(invalid([&] { parse_representation(G, "regular^99999999999"); }).find("too large"),
            std::string::npos);
  EXPECT_NE(invalid([&] { parse_representation(G, "irrep99999999999999999999"); }).find("irrep"),
            std::string::npos);
  EXPECT_NE(invalid([&] { parse_representation(G, "irrepx"); }).find("unknown representation"),
            std::string::npos);
  // regular^99999999 is 8e8-dimensional: refused by the limit, not built.
  const std::string e = invalid([&] { parse_representation(G, "regular^99999999"); });
  EXPECT_NE(e.find("limit"), std::string::npos) << e;
  // (regular*regular)^9 * regular: 4608 dimensions x 8 elements fits, one more factor does not.
  EXPECT_EQ(parse_representation(G, "(regular*regular)^9").dim(), 576);
  EXPECT_NE(invalid([&] {
              parse_representation(G, "regular*regular*regular*regular*regular*regular");
            }).find("the tensor product"),
            std::string::npos);
  // A densely stored representation is bounded by the work of its construction checks.
  const RepLimits small{.max_dim = 1 << 16, .max_entries = 1 << 28, .max_dense_work = 1e6};
  EXPECT_NE(invalid([&] { parse_representation(G, "irrep4^40", {}, small); }).find("densely"),
            std::string::npos);
  EXPECT_EQ(parse_representation(G, "irrep4^4", {}, small).dim(), 8);
}

TEST(RepSyntaxHostile, DeepNestingIsRefusedNotAStackOverflow) {
  const GroupPtr G = c2();
  EXPECT_EQ(parse_representation(G, std::string(50, '(') + "sign" + std::string(50, ')')).dim(), 1);
  const std::string deep = std::string(100000, '(') + "sign" + std::string(100000, ')');
  EXPECT_NE(invalid([&] { parse_representation(G, deep); }).find("nested deeper"),
            std::string::npos);
}

TEST(GroupByNameHostile, OrdersAboveTheLimitAreRefusedBeforeBuilding) {
  EXPECT_EQ(group_by_name("D4xC2")->order(), 16);
  EXPECT_NE(invalid([] { group_by_name("S9"); }).find("above the limit"), std::string::npos);
  EXPECT_NE(invalid([] { group_by_name("C999999999"); }).find("above the limit"),
            std::string::npos);
  EXPECT_NE(invalid([] { group_by_name("C50xC50xC50"); }).find("the product"), std::string::npos);
  EXPECT_NE(invalid([] { group_by_name("C2xC2", 3); }).find("limit of 3"), std::string::npos);
  std::string many = "C1";
  for (int i = 0; i < 40; ++i) many += "xC1";
  EXPECT_NE(invalid([&] { group_by_name(many); }).find("factors"), std::string::npos);
  EXPECT_NE(invalid([] { group_by_name("C 5"); }).find("not a number"), std::string::npos);
  EXPECT_NE(invalid([] { group_by_name("C+5"); }).find("not a number"), std::string::npos);
}

TEST(CommutantJsonHostile, ValidSpecificationReadsItsParts) {
  const CommutantSpec s = parse_commutant_spec(
      R"({"group": {"name": "C2", "permutations": [[1, 0]]},
          "reps": {"obs": {"signed_perms": [{"perm": [2, 3, 0, 1, 4], "sign": [1, -1, 1, -1, -1]}]},
                   "hid": "regular^8+obs"},
          "in": "obs+trivial^8", "out": "hid", "method": "all"})",
      "spec.json");
  EXPECT_EQ(s.group->order(), 2);
  EXPECT_EQ(s.reps.at("obs").dim(), 5);
  EXPECT_EQ(s.reps.at("hid").dim(), 21);
  EXPECT_EQ(s.in, "obs+trivial^8");
  EXPECT_EQ(s.method, "all");
}

TEST(CommutantJsonHostile, NumbersAreCheckedBeforeTheyAreConverted) {
  auto error = [](const std::string& text) {
    return invalid([&] { parse_commutant_spec(text, "spec.json"); });
  };
  // A sign of 257 was cast to int8_t 1 and accepted.
  std::string e = error(
      R"({"group": "C2", "reps": {"x": {"signed_perms": [{"perm": [1, 0], "sign": [257, 1]}]}}})");
  EXPECT_NE(e.find("spec.json: reps.x.signed_perms[0].sign[0]"), std::string::npos) << e;
  // 1e30 as a point index was a float-to-int conversion with undefined behaviour.
  e = error(R"({"group": {"permutations": [[1e30, 0]]}})");
  EXPECT_NE(e.find("spec.json: group.permutations[0][0]"), std::string::npos) << e;
  e = error(R"({"group": "C2", "reps": {"x": {"signed_perms": [{"perm": [1.0, 0]}]}}})");
  EXPECT_NE(e.find("reps.x.signed_perms[0].perm[0]"), std::string::npos) << e;
  // A number beyond double is nlohmann's out_of_range, not a parse_error.
  e = error(R"({"group": "C2", "in": 1e400})");
  EXPECT_NE(e.find("spec.json"), std::string::npos) << e;
  e = error(R"({"group": "S12"})");
  EXPECT_NE(e.find("spec.json: group"), std::string::npos) << e;
  EXPECT_NE(e.find("above the limit"), std::string::npos) << e;
  e = error(R"({"group": "C2", "reps": {"x": {"signed_perms": [{"perm": []}]}}})");
  EXPECT_NE(e.find("non-empty"), std::string::npos) << e;
  e = error(R"({"group": "C2", "reps": {"R": {"matrices": [[[1, 0], [0, "a"]]]}}})");
  EXPECT_NE(e.find("reps.R.matrices[0][1][1]"), std::string::npos) << e;
  // Errors of the builders name the file and the field too.
  e = error(R"({"group": "C2", "reps": {"x": {"signed_perms": [{"perm": [1, 2, 0]}]}}})");
  EXPECT_NE(e.find("spec.json: reps.x"), std::string::npos) << e;
  e = error(R"({"group": "C2", "reps": {"x": "regular^^2"}})");
  EXPECT_NE(e.find("spec.json: reps.x"), std::string::npos) << e;
  EXPECT_NE(e.find("position"), std::string::npos) << e;
}

}  // namespace
}  // namespace symflow::eq
