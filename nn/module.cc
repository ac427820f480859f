#include "nn/module.h"

#include <set>
#include <stdexcept>

namespace symflow::nn {

template <class T>
void Module<T>::visit_parameters(const Visitor& f, const std::string& prefix) {
  for (auto& [local, p] : params_) f(prefix + local, *p);
  for (auto& [name, child] : children_) child->visit_parameters(f, prefix + name + ".");
}

template <class T>
std::vector<std::pair<std::string, ad::Param<T>*>> Module<T>::named_parameters(
    const std::string& prefix) {
  std::vector<std::pair<std::string, ad::Param<T>*>> out;
  visit_parameters([&](const std::string& n, ad::Param<T>& p) { out.emplace_back(n, &p); }, prefix);
  return out;
}

template <class T>
ParamList<T> Module<T>::parameters(const std::string& prefix) {
  ParamList<T> out;
  std::set<std::string> seen;
  visit_parameters(
      [&](const std::string& n, ad::Param<T>& p) {
        if (!seen.insert(n).second)
          throw std::logic_error("Module: two parameters named '" + n + "'");
        p.name = n;
        out.push_back(&p);
      },
      prefix);
  return out;
}

template <class T>
int64_t Module<T>::num_parameters() {
  int64_t n = 0;
  visit_parameters([&](const std::string&, ad::Param<T>& p) { n += p.value.numel(); });
  return n;
}

template <class T>
ad::Param<T>& Module<T>::add_param(const std::string& name, ad::Shape shape) {
  if (name.empty() || name.find('.') != std::string::npos)
    throw std::invalid_argument("Module::add_param: local name '" + name +
                                "' must be non-empty and contain no '.'");
  for (auto& [local, p] : params_)
    if (local == name)
      throw std::invalid_argument("Module::add_param: duplicate parameter '" + name + "'");
  params_.emplace_back(name, std::make_unique<ad::Param<T>>(name, shape));
  return *params_.back().second;
}

template <class T>
void Module<T>::add_module(const std::string& name, Module* child) {
  if (child == nullptr || name.empty())
    throw std::invalid_argument("Module::add_module: null child or empty name '" + name + "'");
  for (auto& [n, c] : children_)
    if (n == name)
      throw std::invalid_argument("Module::add_module: duplicate sub-module '" + name + "'");
  children_.emplace_back(name, child);
}

template class Module<float>;
template class Module<double>;

}  // namespace symflow::nn
