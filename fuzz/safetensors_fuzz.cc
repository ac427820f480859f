// Fuzz target: safetensors files (nn/safetensors.h) and the checkpoint loading on top of them
// (nn/checkpoint.h), the path of every `symflow eval` / resume.
//
// The input is the whole file. A rejected file must be a std::runtime_error (the documented
// error of SafeTensors::load and of the checkpoint readers, naming the file and the tensor); any
// other exception, crash or sanitizer report is a finding. An accepted file must give every
// tensor back at its own shape and dtype, with exactly shape x dtype-size bytes.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <stdexcept>
#include <string>

#include "fuzz/fuzz_util.h"
#include "nn/checkpoint.h"
#include "nn/safetensors.h"

namespace {

using namespace symflow;

// The model a checkpoint seed of fuzz/corpus/safetensors was written for: "w" (2, 3), "b" (3),
// AdamW (slots exp_avg, exp_avg_sq) and an EMA.
struct Model {
  ad::Param<float> w{"w", {2, 3}}, b{"b", {3}};
  nn::ParamList<float> params() { return {&w, &b}; }
};

template <class T>
void read_back(const nn::SafeTensors& st, const std::string& name) {
  const ad::Shape& s = st.shape(name);
  const int64_t n = s.numel_checked();  // the loader checked it: must not throw
  ad::Tensor<T> t = st.get<T>(name);
  if (t.numel() != n || t.shape() != s) fuzz::finding("tensor '" + name + "' read back wrongly");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  nn::SafeTensors st;
  try {
    st = nn::SafeTensors::from_stream(in, size, "fuzz.safetensors");
  } catch (const std::runtime_error& e) {
    fuzz::rejected(e.what());
    return 0;  // rejected with the documented error
  }
  for (const std::string& name : st.names()) {
    if (st.dtype(name) == nn::DType::kF32)
      read_back<float>(st, name);
    else
      read_back<double>(st, name);
  }
  // The checkpoint readers: parameters, optimiser state and EMA of a small model.
  Model m;
  nn::AdamW<float> opt(m.params(), {.lr = 1e-3});
  nn::EMA<float> ema(m.params());
  try {
    nn::get_params<float>(st, m.params(), "model.");
    nn::get_optimizer<float>(st, opt);
    nn::get_ema<float>(st, ema);
  } catch (const std::runtime_error&) {
  }
  try {
    nn::get_params<float>(st, m.params());  // load_params: names without a prefix
  } catch (const std::runtime_error&) {
  }
  return 0;
}
