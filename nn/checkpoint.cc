#include "nn/checkpoint.h"

#include <cmath>
#include <cstdio>
#include <set>
#include <stdexcept>

namespace symflow::nn {

namespace {

std::string label(const SafeTensors& st) {
  return "checkpoint '" + (st.source().empty() ? std::string("<memory>") : st.source()) + "'";
}

// Throws, naming the checkpoint and the tensor, unless `name` is in the file with dtype T and
// the given shape.
template <class T>
void check_entry(const SafeTensors& st, const std::string& name, const ad::Shape& shape) {
  if (!st.contains(name)) throw std::runtime_error(label(st) + ": missing tensor '" + name + "'");
  if (st.dtype(name) != dtype_of<T>())
    throw std::runtime_error(label(st) + ": tensor '" + name + "': dtype " +
                             dtype_name(st.dtype(name)) + " in the file vs " +
                             dtype_name(dtype_of<T>()) + " expected");
  if (st.shape(name) != shape)
    throw std::runtime_error(label(st) + ": tensor '" + name + "': shape " + st.shape(name).str() +
                             " in the file vs " + shape.str() + " expected");
}

// Copies a tensor of the file into dst after check_entry.
template <class T>
void read_checked(const SafeTensors& st, const std::string& name, ad::Tensor<T>& dst) {
  check_entry<T>(st, name, dst.shape());
  st.read(name, dst);
}

std::string format_double(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

// A count in the metadata (a step or an update count): a non-negative decimal integer.
int64_t parse_count(const SafeTensors& st, const std::string& key) {
  const std::string& s = st.meta(key);
  long long v = -1;
  try {
    size_t pos = 0;
    v = std::stoll(s, &pos);
    if (pos != s.size()) v = -1;
  } catch (const std::exception&) {
    v = -1;
  }
  if (v < 0)
    throw std::runtime_error(label(st) + ": metadata '" + key + "' = '" + s +
                             "' is not a non-negative integer");
  return v;
}

// A learning rate in the metadata: a finite number >= 0 (a NaN would silently train nothing).
double parse_rate(const SafeTensors& st, const std::string& key) {
  const std::string& s = st.meta(key);
  double v = std::nan("");
  try {
    size_t pos = 0;
    v = std::stod(s, &pos);
    if (pos != s.size()) v = std::nan("");
  } catch (const std::exception&) {
    v = std::nan("");
  }
  if (!(std::isfinite(v) && v >= 0))
    throw std::runtime_error(label(st) + ": metadata '" + key + "' = '" + s +
                             "' is not a finite number >= 0");
  return v;
}

bool starts_with(const std::string& s, const std::string& p) { return s.rfind(p, 0) == 0; }

}  // namespace

template <class T>
void put_params(SafeTensors& st, const ParamList<T>& params, const std::string& prefix) {
  std::set<std::string> seen;
  for (const ad::Param<T>* p : params) {
    if (p->name.empty()) throw std::invalid_argument("put_params: a parameter has no name");
    if (!seen.insert(p->name).second)
      throw std::invalid_argument("put_params: duplicate parameter name '" + p->name + "'");
    st.add(prefix + p->name, p->value);
  }
}

template <class T>
void get_params(const SafeTensors& st, const ParamList<T>& params, const std::string& prefix,
                bool strict) {
  std::set<std::string> expected;
  for (const ad::Param<T>* p : params) {
    if (!expected.insert(prefix + p->name).second)
      throw std::invalid_argument("get_params: duplicate parameter name '" + p->name + "'");
  }
  // Check everything before writing anything, so a failed load leaves the model untouched.
  for (const ad::Param<T>* p : params) check_entry<T>(st, prefix + p->name, p->value.shape());
  if (strict) {
    for (const std::string& name : st.names())
      if (starts_with(name, prefix) && !expected.count(name))
        throw std::runtime_error(label(st) + ": extra tensor '" + name +
                                 "' that no parameter of the model has");
  }
  for (ad::Param<T>* p : params) read_checked(st, prefix + p->name, p->value);
}

template <class T>
void put_optimizer(SafeTensors& st, Optimizer<T>& opt, const std::string& prefix) {
  for (const OptimizerState<T>& s : opt.state())
    st.add(prefix + s.param_name + "." + s.slot, *s.buffer);
  st.metadata()[prefix + "kind"] = opt.kind();
  st.metadata()[prefix + "step"] = std::to_string(opt.step_count());
  st.metadata()[prefix + "lr"] = format_double(opt.lr());
}

template <class T>
void get_optimizer(const SafeTensors& st, Optimizer<T>& opt, const std::string& prefix) {
  const std::string& kind = st.meta(prefix + "kind");
  if (kind != opt.kind())
    throw std::runtime_error(label(st) + ": optimiser kind '" + kind + "' in the file vs '" +
                             opt.kind() + "' expected");
  std::set<std::string> expected;
  std::vector<OptimizerState<T>> state = opt.state();
  for (const OptimizerState<T>& s : state) expected.insert(prefix + s.param_name + "." + s.slot);
  for (const std::string& name : st.names())
    if (starts_with(name, prefix) && !expected.count(name))
      throw std::runtime_error(label(st) + ": extra optimiser tensor '" + name + "'");
  for (const OptimizerState<T>& s : state)
    read_checked(st, prefix + s.param_name + "." + s.slot, *s.buffer);
  opt.set_step_count(parse_count(st, prefix + "step"));
  opt.set_lr(parse_rate(st, prefix + "lr"));
}

template <class T>
void put_ema(SafeTensors& st, EMA<T>& ema, const std::string& prefix) {
  for (const OptimizerState<T>& s : ema.state()) st.add(prefix + s.param_name, *s.buffer);
  st.metadata()[prefix + "num_updates"] = std::to_string(ema.num_updates());
}

template <class T>
void get_ema(const SafeTensors& st, EMA<T>& ema, const std::string& prefix) {
  std::set<std::string> expected;
  std::vector<OptimizerState<T>> state = ema.state();
  for (const OptimizerState<T>& s : state) expected.insert(prefix + s.param_name);
  for (const std::string& name : st.names())
    if (starts_with(name, prefix) && !expected.count(name))
      throw std::runtime_error(label(st) + ": extra EMA tensor '" + name + "'");
  for (const OptimizerState<T>& s : state) read_checked(st, prefix + s.param_name, *s.buffer);
  ema.set_num_updates(parse_count(st, prefix + "num_updates"));
}

template <class T>
void save_params(const std::string& path, const ParamList<T>& params, const Metadata& meta) {
  SafeTensors st;
  put_params(st, params);
  st.metadata() = meta;
  st.save(path);
}

template <class T>
Metadata load_params(const std::string& path, const ParamList<T>& params) {
  SafeTensors st = SafeTensors::load(path);
  get_params(st, params);
  return st.metadata();
}

template <class T>
void save_checkpoint(const std::string& path, const ParamList<T>& params,
                     NoDeduce<Optimizer<T>>* opt, NoDeduce<EMA<T>>* ema, const Metadata& meta) {
  SafeTensors st;
  st.metadata() = meta;
  put_params(st, params, "model.");
  if (opt) put_optimizer(st, *opt);
  if (ema) put_ema(st, *ema);
  st.save(path);
}

template <class T>
Metadata load_checkpoint(const std::string& path, const ParamList<T>& params,
                         NoDeduce<Optimizer<T>>* opt, NoDeduce<EMA<T>>* ema) {
  SafeTensors st = SafeTensors::load(path);
  get_params(st, params, "model.");
  if (opt) get_optimizer(st, *opt);
  if (ema) get_ema(st, *ema);
  return st.metadata();
}

#define SYMFLOW_NN_CHECKPOINT(T)                                                                  \
  template void put_params<T>(SafeTensors&, const ParamList<T>&, const std::string&);             \
  template void get_params<T>(const SafeTensors&, const ParamList<T>&, const std::string&, bool); \
  template void put_optimizer<T>(SafeTensors&, Optimizer<T>&, const std::string&);                \
  template void get_optimizer<T>(const SafeTensors&, Optimizer<T>&, const std::string&);          \
  template void put_ema<T>(SafeTensors&, EMA<T>&, const std::string&);                            \
  template void get_ema<T>(const SafeTensors&, EMA<T>&, const std::string&);                      \
  template void save_params<T>(const std::string&, const ParamList<T>&, const Metadata&);         \
  template Metadata load_params<T>(const std::string&, const ParamList<T>&);                      \
  template void save_checkpoint<T>(const std::string&, const ParamList<T>&, Optimizer<T>*,        \
                                   EMA<T>*, const Metadata&);                                     \
  template Metadata load_checkpoint<T>(const std::string&, const ParamList<T>&, Optimizer<T>*,    \
                                       EMA<T>*);
SYMFLOW_NN_CHECKPOINT(float)
SYMFLOW_NN_CHECKPOINT(double)
#undef SYMFLOW_NN_CHECKPOINT

}  // namespace symflow::nn
