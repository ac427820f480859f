#include "equivariance/rep_parser.h"

#include <cctype>
#include <stdexcept>

#include "equivariance/irreps.h"

namespace symflow::eq {
namespace {

class Parser {
 public:
  Parser(const GroupPtr& g, const std::string& s,
         const std::map<std::string, Representation>& named, const RepLimits& limits)
      : g_(g), s_(s), named_(named), limits_(limits) {}

  Representation parse() {
    Representation r = expr();
    skip();
    if (pos_ != s_.size()) fail("unexpected '" + std::string(1, s_[pos_]) + "'");
    return r;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    throw std::invalid_argument("representation \"" + s_ + "\" at position " +
                                std::to_string(pos_) + ": " + what);
  }
  void skip() {
    while (pos_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[pos_]))) ++pos_;
  }
  bool eat(char c) {
    skip();
    if (pos_ < s_.size() && s_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }
  // Refuses (before building it) a representation of dimension `dim`, densely stored unless
  // `signed_perm`, that exceeds the limits; `what` names the operation.
  void check_size(int64_t dim, bool signed_perm, const std::string& what) const {
    const double order = g_->order(), d = double(dim);
    const double entries = signed_perm ? order * d : order * d * d;
    const double work = signed_perm ? 0.0 : order * g_->num_generators() * d * d * d;
    if (dim > limits_.max_dim)
      fail(what + " has dimension " + std::to_string(dim) + ", above the limit of " +
           std::to_string(limits_.max_dim));
    if (entries > double(limits_.max_entries))
      fail(what + " of dimension " + std::to_string(dim) + " would store " +
           std::to_string(int64_t(entries)) + " entries for " + g_->name() +
           ", above the limit of " + std::to_string(limits_.max_entries));
    if (work > limits_.max_dense_work)
      fail(what + " of dimension " + std::to_string(dim) + " is stored densely (" +
           std::to_string(int64_t(d)) + " x " + std::to_string(int64_t(d)) + " matrices for " +
           g_->name() + "), too large to build and check");
  }
  // A decimal number of at most 9 digits (so it fits an int), or a clear error naming `what`.
  int number(size_t start, size_t end, const char* what) const {
    if (end - start > 9)
      fail(std::string(what) + " " + s_.substr(start, end - start) + " is too large");
    int v = 0;
    for (size_t i = start; i < end; ++i) v = v * 10 + (s_[i] - '0');
    return v;
  }

  Representation expr() {
    std::vector<Representation> parts{term()};
    while (eat('+')) parts.push_back(term());
    if (parts.size() == 1) return parts[0];
    int64_t dim = 0;
    bool signed_perm = true;
    for (const auto& p : parts) {
      dim += p.dim();
      signed_perm &= p.is_signed_perm();
    }
    check_size(dim, signed_perm, "the direct sum");
    Representation r = direct_sum(parts);
    std::string name;
    for (auto& p : parts) name += (name.empty() ? "" : "+") + p.name();
    return r.renamed(name);
  }
  Representation term() {
    Representation r = factor();
    while (eat('*')) {
      Representation b = factor();
      check_size(int64_t(r.dim()) * b.dim(), r.is_signed_perm() && b.is_signed_perm(),
                 "the tensor product " + r.name() + "*" + b.name());
      r = tensor(r, b).renamed(r.name() + "*" + b.name());
    }
    return r;
  }
  Representation factor() {
    Representation r = atom();
    if (eat('^')) {
      skip();
      size_t start = pos_;
      while (pos_ < s_.size() && std::isdigit(static_cast<unsigned char>(s_[pos_]))) ++pos_;
      if (start == pos_) fail("expected a multiplicity after '^'");
      const int k = number(start, pos_, "multiplicity");
      if (k < 1) fail("multiplicity must be >= 1");
      // Also bounds k for a representation of dimension 0 (k copies are held while summing).
      if (k > limits_.max_dim)
        fail("multiplicity " + std::to_string(k) + " is above the limit of " +
             std::to_string(limits_.max_dim));
      check_size(int64_t(r.dim()) * k, r.is_signed_perm(), r.name() + "^" + std::to_string(k));
      r = multiple(r, k);
    }
    return r;
  }
  Representation atom() {
    if (eat('(')) {
      // The parser recurses once per parenthesis: bound the depth, not the stack.
      if (++depth_ > kMaxDepth) fail("parentheses nested deeper than " + std::to_string(kMaxDepth));
      Representation r = expr();
      if (!eat(')')) fail("expected ')'");
      --depth_;
      return r.renamed("(" + r.name() + ")");
    }
    skip();
    size_t start = pos_;
    while (pos_ < s_.size() &&
           (std::isalnum(static_cast<unsigned char>(s_[pos_])) || s_[pos_] == '_'))
      ++pos_;
    if (start == pos_)
      fail(pos_ < s_.size() ? "unexpected '" + std::string(1, s_[pos_]) + "'" : "unexpected end");
    std::string name = s_.substr(start, pos_ - start);
    auto it = named_.find(name);
    if (it != named_.end()) return it->second;
    if (name == "trivial") return trivial(g_);
    if (name == "sign") return sign(g_);
    if (name == "regular") return regular(g_);
    if (name == "defining" || name == "std") return defining(g_);
    if (name.rfind("irrep", 0) == 0 && name.size() > 5 &&
        name.find_first_not_of("0123456789", 5) == std::string::npos) {
      const size_t k = static_cast<size_t>(number(start + 5, pos_, "irrep index"));
      const auto& irs = irreps(g_);
      if (k >= irs.size())
        fail("'" + name + "': " + g_->name() + " has " + std::to_string(irs.size()) + " irreps");
      return irs[k].rep;
    }
    pos_ = start;
    fail("unknown representation '" + name +
         "' (use trivial, sign, regular, defining, irrep<k> or a named one)");
  }

  const GroupPtr& g_;
  const std::string& s_;
  const std::map<std::string, Representation>& named_;
  const RepLimits& limits_;
  size_t pos_ = 0;
  int depth_ = 0;
  static constexpr int kMaxDepth = 100;
};

}  // namespace

Representation parse_representation(const GroupPtr& group, const std::string& spec,
                                    const std::map<std::string, Representation>& named,
                                    const RepLimits& limits) {
  if (!group) throw std::invalid_argument("representation \"" + spec + "\": no group");
  return Parser(group, spec, named, limits).parse();
}

}  // namespace symflow::eq
