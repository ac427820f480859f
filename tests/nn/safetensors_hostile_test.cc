// Hostile safetensors files and checkpoint metadata: every one is a std::runtime_error naming the
// file and the tensor or key, never an overflow, a huge allocation or a silently wrong value.
// (The seeds of fuzz/corpus/safetensors and the fuzz target fuzz/safetensors_fuzz.cc go further.)
#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

#include "nn/checkpoint.h"
#include "nn/safetensors.h"
#include "tests/support/scratch.h"

namespace symflow::nn {
namespace {

// A safetensors byte string: the 8-byte little-endian length, the header, the data.
std::string file_bytes(const std::string& header, const std::string& data = "") {
  std::string s(8, '\0');
  const uint64_t n = header.size();
  for (int i = 0; i < 8; ++i) s[i] = static_cast<char>((n >> (8 * i)) & 0xff);
  return s + header + data;
}

SafeTensors parse(const std::string& bytes, const std::string& source = "hostile.safetensors") {
  std::istringstream in(bytes);
  return SafeTensors::from_stream(in, bytes.size(), source);
}

// The message of the std::runtime_error that parsing `bytes` throws ("" if it does not throw).
std::string parse_error(const std::string& bytes) {
  try {
    parse(bytes);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

TEST(ShapeNumelChecked, CountsAndRefusesOverflowInAnyOrder) {
  EXPECT_EQ((ad::Shape{3, 4, 5}).numel_checked(), 60);
  EXPECT_EQ((ad::Shape{}).numel_checked(), 1);
  EXPECT_EQ((ad::Shape{int64_t(1) << 62, 0}).numel_checked(), 0);
  EXPECT_EQ((ad::Shape{int64_t(1) << 31, int64_t(1) << 31}).numel_checked(), int64_t(1) << 62);
  // 2^62 x 4 = 2^64 (numel() would overflow: undefined behaviour, in practice 0) is refused,
  // also with a 0 in front (the strides would still overflow).
  const ad::Shape big{int64_t(1) << 62, 4};
  EXPECT_THROW(big.numel_checked(), std::overflow_error);
  EXPECT_THROW((ad::Shape{0, int64_t(1) << 62, 4}).numel_checked(), std::overflow_error);
  ad::Shape neg;
  neg.rank = 2;
  neg.dim = {3, -1, 0, 0};
  EXPECT_THROW(neg.numel_checked(), std::invalid_argument);
  ad::Shape rank5;
  rank5.rank = 5;
  EXPECT_THROW(rank5.numel_checked(), std::invalid_argument);
}

TEST(SafeTensorsHostile, OverflowingShapeIsRefusedNotReportedAsZeroBytes) {
  // The case of issue 11: (2^62, 4) F32 was "needs 0 bytes" and loaded as an empty tensor.
  const std::string e = parse_error(
      file_bytes(R"({"w":{"dtype":"F32","shape":[4611686018427387904,4],"data_offsets":[0,0]}})"));
  EXPECT_NE(e.find("hostile.safetensors"), std::string::npos) << e;
  EXPECT_NE(e.find("tensor 'w'"), std::string::npos) << e;
  EXPECT_NE(e.find("overflows"), std::string::npos) << e;
  // 2^61 x 1 F64 fits in int64 elements but not in 2^64 bytes.
  const std::string e2 = parse_error(
      file_bytes(R"({"w":{"dtype":"F64","shape":[4611686018427387904,1],"data_offsets":[0,0]}})"));
  EXPECT_NE(e2.find("tensor 'w'"), std::string::npos) << e2;
  EXPECT_NE(e2.find("2^64 bytes"), std::string::npos) << e2;
}

TEST(SafeTensorsHostile, NonIntegerShapesAndOffsetsAreRefusedByName) {
  const std::string data(8, '\0');
  for (const char* header : {
           R"({"t":{"dtype":"F32","shape":[1e30],"data_offsets":[0,8]}})",
           R"({"t":{"dtype":"F32","shape":[2.5],"data_offsets":[0,8]}})",
           R"({"t":{"dtype":"F32","shape":[-2],"data_offsets":[0,8]}})",
           R"({"t":{"dtype":"F32","shape":[18446744073709551615],"data_offsets":[0,8]}})",
           R"({"t":{"dtype":"F32","shape":["2"],"data_offsets":[0,8]}})",
       }) {
    const std::string e = parse_error(file_bytes(header, data));
    EXPECT_NE(e.find("tensor 't': shape entry 0"), std::string::npos) << header << ": " << e;
  }
  for (const char* header : {
           R"({"t":{"dtype":"F32","shape":[2],"data_offsets":[-8,0]}})",
           R"({"t":{"dtype":"F32","shape":[2],"data_offsets":[0,8.0]}})",
           R"({"t":{"dtype":"F32","shape":[2],"data_offsets":[0]}})",
           R"({"t":{"dtype":"F32","shape":[2],"data_offsets":{"a":0}}})",
       }) {
    const std::string e = parse_error(file_bytes(header, data));
    EXPECT_NE(e.find("tensor 't': data_offsets"), std::string::npos) << header << ": " << e;
  }
  EXPECT_NE(parse_error(file_bytes(R"({"t":{"dtype":7,"shape":[2],"data_offsets":[0,8]}})", data))
                .find("tensor 't': dtype is not a string"),
            std::string::npos);
  EXPECT_NE(parse_error(file_bytes(R"({"t":{"shape":[2],"data_offsets":[0,8]}})", data))
                .find("tensor 't': no \"dtype\""),
            std::string::npos);
  EXPECT_NE(parse_error(file_bytes(R"({"t":[1,2]})", data)).find("tensor 't': the entry is not"),
            std::string::npos);
  // An end offset far beyond the file.
  const std::string e = parse_error(file_bytes(
      R"({"t":{"dtype":"F32","shape":[2],"data_offsets":[0,18446744073709551615]}})", data));
  EXPECT_NE(e.find("truncated: tensor 't'"), std::string::npos) << e;
}

TEST(SafeTensorsHostile, FromStreamReadsWhatSaveWrote) {
  SafeTensors st;
  ad::Tensor<float> w({2, 3});
  for (int i = 0; i < 6; ++i) w[i] = 0.25f * float(i);
  ad::Tensor<double> b({2});
  b[0] = -1.5;
  b[1] = 1e300;
  st.add("w", w);
  st.add("b", b);
  st.metadata()["k"] = "v";
  const std::string path = test::scratch_path("stream.safetensors");
  st.save(path);
  std::ifstream f(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(f)), {});
  const SafeTensors in = parse(bytes, "memory");
  EXPECT_EQ(in.source(), "memory");
  EXPECT_EQ(in.meta("k"), "v");
  const ad::Tensor<float> w2 = in.get<float>("w");
  const ad::Tensor<double> b2 = in.get<double>("b");
  ASSERT_EQ(w2.shape(), w.shape());
  for (int i = 0; i < 6; ++i) EXPECT_EQ(w2[i], w[i]);
  EXPECT_EQ(b2[0], -1.5);
  EXPECT_EQ(b2[1], 1e300);
  // Cut anywhere inside the data: an error naming the file, never a partial tensor.
  for (size_t cut : {bytes.size() - 1, bytes.size() - 8, bytes.size() - 30})
    EXPECT_NE(parse_error(bytes.substr(0, cut)).find("hostile.safetensors"), std::string::npos)
        << cut;
}

TEST(CheckpointHostile, NonFiniteOrNegativeOptimiserMetadataIsRefused) {
  ad::Param<float> w("w", {3});
  AdamW<float> opt({&w}, {.lr = 0.01});
  EMA<float> ema({&w});
  auto error_with = [&](const std::string& key, const std::string& value) -> std::string {
    SafeTensors st;
    put_params<float>(st, {&w}, "model.");
    put_optimizer<float>(st, opt);
    put_ema<float>(st, ema);
    st.metadata()[key] = value;
    try {
      get_optimizer<float>(st, opt);
      get_ema<float>(st, ema);
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_EQ(error_with("unrelated", "x"), "");
  for (const char* lr : {"nan", "inf", "-0.1", "1e400", "0.1x", ""}) {
    const std::string e = error_with("optimizer.lr", lr);
    EXPECT_NE(e.find("metadata 'optimizer.lr'"), std::string::npos) << lr << ": " << e;
  }
  for (const char* n : {"-1", "1.5", "99999999999999999999", "x"}) {
    EXPECT_NE(error_with("optimizer.step", n).find("metadata 'optimizer.step'"), std::string::npos)
        << n;
    EXPECT_NE(error_with("ema.num_updates", n).find("metadata 'ema.num_updates'"),
              std::string::npos)
        << n;
  }
}

}  // namespace
}  // namespace symflow::nn
