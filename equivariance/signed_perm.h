// A signed permutation: the representation type every task uses for its reflection.
//
// Applied to a vector x it gives y with y[i] = sign[i] * x[perm[i]]. As a matrix P this is
// P(i, perm[i]) = sign[i], an orthogonal matrix. Tasks in sims/ describe the action of g_r on
// observations and actions this way; equivariance/ turns it into a Representation.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace symflow::eq {

struct SignedPerm {
  std::vector<int> perm;     // source index of each output entry (size n)
  std::vector<int8_t> sign;  // +1 or -1 for each output entry (size n)

  int size() const { return static_cast<int>(perm.size()); }

  // The identity on n entries.
  static SignedPerm identity(int n) {
    SignedPerm p;
    p.perm.resize(n);
    p.sign.assign(n, 1);
    for (int i = 0; i < n; ++i) p.perm[i] = i;
    return p;
  }

  // y = P x. x and y have size() entries and must not alias.
  template <class T>
  void apply(const T* x, T* y) const {
    for (int i = 0; i < size(); ++i) y[i] = sign[i] > 0 ? x[perm[i]] : -x[perm[i]];
  }

  // The composition (this ∘ other): (this ∘ other) x = this (other x).
  SignedPerm compose(const SignedPerm& other) const {
    check_same_size(other, "compose");
    SignedPerm r;
    r.perm.resize(size());
    r.sign.resize(size());
    for (int i = 0; i < size(); ++i) {
      r.perm[i] = other.perm[perm[i]];
      r.sign[i] = static_cast<int8_t>(sign[i] * other.sign[perm[i]]);
    }
    return r;
  }

  bool operator==(const SignedPerm& o) const { return perm == o.perm && sign == o.sign; }

  // Empty when this applied twice is the identity (an involution, as a reflection g_r must be);
  // otherwise what it does instead, e.g. "applied twice sends entry 0 to -entry 2".
  std::string involution_defect() const {
    const SignedPerm twice = compose(*this);
    for (int i = 0; i < size(); ++i)
      if (twice.perm[i] != i || twice.sign[i] != 1)
        return "applied twice sends entry " + std::to_string(i) + " to " +
               (twice.sign[i] < 0 ? "-" : "") + "entry " + std::to_string(twice.perm[i]);
    return "";
  }
  bool is_involution() const { return involution_defect().empty(); }

  // Throws std::invalid_argument naming `what` unless perm is a permutation of 0..n-1 and
  // every sign is +-1.
  void validate(const std::string& what) const {
    if (sign.size() != perm.size())
      throw std::invalid_argument(what + ": signed permutation has " + std::to_string(perm.size()) +
                                  " indices but " + std::to_string(sign.size()) + " signs");
    std::vector<char> seen(perm.size(), 0);
    for (int i = 0; i < size(); ++i) {
      if (perm[i] < 0 || perm[i] >= size() || seen[perm[i]])
        throw std::invalid_argument(what + ": entry " + std::to_string(i) + " has source index " +
                                    std::to_string(perm[i]) + ", not a permutation of 0.." +
                                    std::to_string(size() - 1));
      seen[perm[i]] = 1;
      if (sign[i] != 1 && sign[i] != -1)
        throw std::invalid_argument(what + ": entry " + std::to_string(i) + " has sign " +
                                    std::to_string(int(sign[i])) + ", expected +1 or -1");
    }
  }

 private:
  void check_same_size(const SignedPerm& o, const char* op) const {
    if (o.size() != size())
      throw std::invalid_argument(std::string("SignedPerm::") + op + ": sizes " +
                                  std::to_string(size()) + " and " + std::to_string(o.size()));
  }
};

}  // namespace symflow::eq
