// The safetensors reader/writer and training checkpoints: byte layout, strict loading with named
// errors, corrupt files, and exact resume of optimiser and EMA state.
#include "nn/checkpoint.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "tests/support/scratch.h"

namespace symflow::nn {
namespace {

namespace fs = std::filesystem;
using ad::Param;
using ad::Tensor;

// A file name in this process's own scratch folder (unique per run).
std::string temp_path(const std::string& name) { return test::scratch_path(name); }

std::string read_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// Runs f and returns the message of the exception it throws ("" if none).
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

Tensor<float> iota_f(ad::Shape s, float start) {
  Tensor<float> t(s);
  for (int64_t i = 0; i < t.numel(); ++i) t[i] = start + 0.5f * static_cast<float>(i);
  return t;
}

TEST(SafeTensors, RoundTripKeepsValuesShapesDtypesAndMetadata) {
  SafeTensors st;
  st.add("a.weight", iota_f({2, 3}, 1.0f));
  Tensor<double> d({1, 2, 1, 2});
  for (int i = 0; i < 4; ++i) d[i] = 1.0 / (i + 3);
  st.add("b", d);
  Tensor<float> scalar(ad::Shape{});
  scalar[0] = 42.0f;
  st.add("scalar", scalar);
  st.metadata()["step"] = "17";
  const std::string path = temp_path("roundtrip.safetensors");
  st.save(path);
  EXPECT_FALSE(fs::exists(path + ".tmp"));

  SafeTensors in = SafeTensors::load(path);
  EXPECT_EQ(in.names(), (std::vector<std::string>{"a.weight", "b", "scalar"}));
  EXPECT_EQ(in.dtype("a.weight"), DType::kF32);
  EXPECT_EQ(in.dtype("b"), DType::kF64);
  EXPECT_EQ(in.shape("b"), (ad::Shape{1, 2, 1, 2}));
  EXPECT_EQ(in.shape("scalar").rank, 0);
  EXPECT_EQ(in.get<float>("scalar")[0], 42.0f);
  Tensor<float> a = in.get<float>("a.weight");
  for (int i = 0; i < 6; ++i) EXPECT_EQ(a[i], 1.0f + 0.5f * i);
  Tensor<double> b = in.get<double>("b");
  for (int i = 0; i < 4; ++i) EXPECT_EQ(b[i], 1.0 / (i + 3));
  EXPECT_EQ(in.meta("step"), "17");
}

TEST(SafeTensors, ByteLayoutFollowsTheSpec) {
  SafeTensors st;
  st.add("x", iota_f({3}, 0.0f));
  Tensor<double> y({2});
  y[0] = -1.5;
  y[1] = 2.25;
  st.add("y", y);
  st.metadata()["format"] = "pt";
  const std::string path = temp_path("layout.safetensors");
  st.save(path);
  const std::string bytes = read_file(path);
  uint64_t n = 0;
  for (int i = 0; i < 8; ++i)
    n |= static_cast<uint64_t>(static_cast<unsigned char>(bytes[i])) << (8 * i);
  EXPECT_EQ((8 + n) % 8, 0u);                      // data 8-byte aligned
  EXPECT_EQ(bytes.size(), 8 + n + 3 * 4 + 2 * 8);  // no holes, nothing trailing
  const std::string header = bytes.substr(8, n);
  EXPECT_EQ(header.front(), '{');
  auto j = nlohmann::json::parse(header);  // trailing spaces are valid JSON whitespace
  EXPECT_EQ(j["x"]["dtype"], "F32");
  EXPECT_EQ(j["x"]["shape"], nlohmann::json::array({3}));
  EXPECT_EQ(j["x"]["data_offsets"], nlohmann::json::array({0, 12}));
  EXPECT_EQ(j["y"]["dtype"], "F64");
  EXPECT_EQ(j["y"]["data_offsets"], nlohmann::json::array({12, 28}));
  EXPECT_EQ(j["__metadata__"]["format"], "pt");
  double y1;
  std::memcpy(&y1, bytes.data() + 8 + n + 12 + 8, 8);  // little-endian F64 at offset 20
  EXPECT_EQ(y1, 2.25);
}

TEST(SafeTensors, ReadChecksShapeAndDtype) {
  SafeTensors st;
  st.add("w", iota_f({2, 3}, 0.0f));
  Tensor<float> wrong_shape({3, 2});
  std::string e = error_of([&] { st.read("w", wrong_shape); });
  EXPECT_NE(e.find("'w'"), std::string::npos) << e;
  EXPECT_NE(e.find("(2, 3) in the file vs (3, 2)"), std::string::npos) << e;
  Tensor<double> wrong_dtype({2, 3});
  e = error_of([&] { st.read("w", wrong_dtype); });
  EXPECT_NE(e.find("dtype F32 in the file vs F64"), std::string::npos) << e;
  e = error_of([&] { st.get<float>("nope"); });
  EXPECT_NE(e.find("missing tensor 'nope'"), std::string::npos) << e;
}

TEST(SafeTensors, TruncatedAndCorruptFilesAreClearErrors) {
  SafeTensors st;
  st.add("w", iota_f({16}, 0.0f));
  const std::string good = temp_path("good.safetensors");
  st.save(good);
  const std::string bytes = read_file(good);
  const std::string bad = temp_path("bad.safetensors");

  write_file(bad, bytes.substr(0, bytes.size() - 4));  // data cut short
  std::string e = error_of([&] { SafeTensors::load(bad); });
  EXPECT_NE(e.find("truncated"), std::string::npos) << e;
  EXPECT_NE(e.find(bad), std::string::npos) << e;

  write_file(bad, bytes.substr(0, 20));  // header cut short
  e = error_of([&] { SafeTensors::load(bad); });
  EXPECT_NE(e.find("truncated"), std::string::npos) << e;

  write_file(bad, bytes.substr(0, 5));  // not even the length field
  e = error_of([&] { SafeTensors::load(bad); });
  EXPECT_NE(e.find("truncated"), std::string::npos) << e;

  std::string garbage = bytes;
  garbage[8] = 'x';  // header no longer JSON
  write_file(bad, garbage);
  e = error_of([&] { SafeTensors::load(bad); });
  EXPECT_NE(e.find("not valid JSON"), std::string::npos) << e;

  write_file(bad, std::string(8, '\xff') + "{}");  // absurd header length
  e = error_of([&] { SafeTensors::load(bad); });
  EXPECT_NE(e.find("corrupt"), std::string::npos) << e;

  write_file(bad, bytes + "junk");  // trailing bytes
  e = error_of([&] { SafeTensors::load(bad); });
  EXPECT_NE(e.find("trailing"), std::string::npos) << e;

  e = error_of([&] { SafeTensors::load(temp_path("does_not_exist.safetensors")); });
  EXPECT_NE(e.find("cannot open"), std::string::npos) << e;
}

TEST(Checkpoint, LoadParamsNamesMissingExtraAndShapeMismatch) {
  Param<float> w("layer.weight", {2, 3}), b("layer.bias", {2});
  w.value = iota_f({2, 3}, 1.0f);
  b.value = iota_f({2}, -1.0f);
  const std::string path = temp_path("params.safetensors");
  save_params<float>(path, {&w, &b}, {{"arch", "mlp"}});

  Param<float> w2("layer.weight", {2, 3}), b2("layer.bias", {2});
  Metadata meta = load_params<float>(path, {&w2, &b2});
  EXPECT_EQ(meta.at("arch"), "mlp");
  for (int i = 0; i < 6; ++i) EXPECT_EQ(w2.value[i], w.value[i]);
  EXPECT_EQ(b2.value[1], b.value[1]);

  Param<float> extra("layer.gain", {2});
  std::string e = error_of([&] { load_params<float>(path, {&w2, &b2, &extra}); });
  EXPECT_NE(e.find("missing tensor 'layer.gain'"), std::string::npos) << e;

  e = error_of([&] { load_params<float>(path, {&w2}); });
  EXPECT_NE(e.find("extra tensor 'layer.bias'"), std::string::npos) << e;

  Param<float> w_bad("layer.weight", {3, 2});
  w_bad.value.fill(7.0f);
  e = error_of([&] { load_params<float>(path, {&w_bad, &b2}); });
  EXPECT_NE(e.find("'layer.weight'"), std::string::npos) << e;
  EXPECT_NE(e.find("shape (2, 3) in the file vs (3, 2) expected"), std::string::npos) << e;
  EXPECT_EQ(w_bad.value[0], 7.0f);  // a failed load changes nothing

  Param<double> wd("layer.weight", {2, 3}), bd("layer.bias", {2});
  e = error_of([&] { load_params<double>(path, {&wd, &bd}); });
  EXPECT_NE(e.find("dtype F32 in the file vs F64 expected"), std::string::npos) << e;
}

// A tiny least-squares problem whose gradient the test computes by hand, so resume can be
// checked without the tape.
struct ToyTrainer {
  Param<float> w{"w", {8}};
  Param<float> b{"b", {1}};
  ParamList<float> params() { return {&w, &b}; }
  void grad(int step) {
    w.zero_grad();
    b.zero_grad();
    std::mt19937_64 rng(1000 + step);
    std::normal_distribution<float> n;
    for (int r = 0; r < 4; ++r) {
      float x[8], y = n(rng), pred = b.value[0];
      for (int i = 0; i < 8; ++i) pred += w.value[i] * (x[i] = n(rng));
      const float d = 2 * (pred - y) / 4;
      for (int i = 0; i < 8; ++i) w.grad[i] += d * x[i];
      b.grad[0] += d;
    }
  }
};

TEST(Checkpoint, ResumeIsBitExactForAdamWAndEMA) {
  ToyTrainer a;
  for (int i = 0; i < 8; ++i) a.w.value[i] = 0.1f * i;
  AdamW<float> opt(a.params(), {.lr = 0.05});
  EMA<float> ema(a.params());
  CosineSchedule sched({.base_lr = 0.05, .warmup_steps = 2, .total_steps = 20});
  auto train = [&](ToyTrainer& t, Optimizer<float>& o, EMA<float>& e, int from, int to) {
    for (int s = from; s < to; ++s) {
      t.grad(s);
      o.set_lr(sched.lr(s));
      o.step();
      e.update();
    }
  };
  train(a, opt, ema, 0, 6);
  const std::string path = temp_path("resume.safetensors");
  save_checkpoint(path, a.params(), &opt, &ema, {{"epoch", "1"}});
  train(a, opt, ema, 6, 12);

  ToyTrainer r;
  AdamW<float> opt2(r.params(), {.lr = 0.05});
  EMA<float> ema2(r.params());
  Metadata meta = load_checkpoint<float>(path, r.params(), &opt2, &ema2);
  EXPECT_EQ(meta.at("epoch"), "1");
  EXPECT_EQ(meta.at("optimizer.kind"), "adamw");
  EXPECT_EQ(opt2.step_count(), 6);
  EXPECT_EQ(ema2.num_updates(), 6);
  train(r, opt2, ema2, 6, 12);
  for (int i = 0; i < 8; ++i) {
    EXPECT_EQ(r.w.value[i], a.w.value[i]) << i;
    EXPECT_EQ((*ema2.state()[0].buffer)[i], (*ema.state()[0].buffer)[i]) << i;
  }
  EXPECT_EQ(r.b.value[0], a.b.value[0]);
  EXPECT_NE(a.w.value[3], 0.3f);  // training moved the weights

  // The wrong optimiser kind is refused by name.
  ToyTrainer s;
  SGD<float> sgd(s.params(), {.momentum = 0.9});
  std::string e = error_of([&] { load_checkpoint(path, s.params(), &sgd, nullptr); });
  EXPECT_NE(e.find("optimiser kind 'adamw' in the file vs 'sgd' expected"), std::string::npos) << e;
}

}  // namespace
}  // namespace symflow::nn
