#include "equivariance/rep_parser.h"

#include <cctype>
#include <stdexcept>

#include "equivariance/irreps.h"

namespace symflow::eq {
namespace {

class Parser {
 public:
  Parser(const GroupPtr& g, const std::string& s,
         const std::map<std::string, Representation>& named)
      : g_(g), s_(s), named_(named) {}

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
  Representation expr() {
    std::vector<Representation> parts{term()};
    while (eat('+')) parts.push_back(term());
    if (parts.size() == 1) return parts[0];
    Representation r = direct_sum(parts);
    std::string name;
    for (auto& p : parts) name += (name.empty() ? "" : "+") + p.name();
    return r.renamed(name);
  }
  Representation term() {
    Representation r = factor();
    while (eat('*')) {
      Representation b = factor();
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
      int k = std::stoi(s_.substr(start, pos_ - start));
      if (k < 1) fail("multiplicity must be >= 1");
      r = multiple(r, k);
    }
    return r;
  }
  Representation atom() {
    if (eat('(')) {
      Representation r = expr();
      if (!eat(')')) fail("expected ')'");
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
    if (name.rfind("irrep", 0) == 0 && name.size() > 5) {
      size_t k = std::stoul(name.substr(5));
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
  size_t pos_ = 0;
};

}  // namespace

Representation parse_representation(const GroupPtr& group, const std::string& spec,
                                    const std::map<std::string, Representation>& named) {
  return Parser(group, spec, named).parse();
}

}  // namespace symflow::eq
