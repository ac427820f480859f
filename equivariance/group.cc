#include "equivariance/group.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <deque>
#include <map>
#include <stdexcept>

namespace symflow::eq {
namespace {

// prefix + n, written with append (GCC 12 raises a false -Wrestrict on "C" + std::to_string(n)).
std::string cat(const char* prefix, int n) {
  std::string s(prefix);
  s += std::to_string(n);
  return s;
}

// Closes a set of generators under multiplication by breadth-first search. `mul(a, b)` returns
// the product of two element values, `key(v)` a totally ordered key. Returns the element values
// (identity first) and the generator-multiplication table children[j][e] = index of gen_j * e.
template <class V, class Mul, class Key>
std::vector<V> close_under(const std::string& name, const V& identity, const std::vector<V>& gens,
                           int max_order, Mul mul, Key key,
                           std::vector<std::vector<int>>* children) {
  using K = decltype(key(identity));
  std::map<K, int> index;
  std::vector<V> elems{identity};
  index.emplace(key(identity), 0);
  children->assign(gens.size(), {});
  for (size_t head = 0; head < elems.size(); ++head) {
    for (size_t j = 0; j < gens.size(); ++j) {
      V prod = mul(gens[j], elems[head]);
      auto k = key(prod);
      auto it = index.find(k);
      int id;
      if (it == index.end()) {
        if (static_cast<int>(elems.size()) >= max_order)
          throw std::invalid_argument("Group " + name + ": the generators do not close within " +
                                      std::to_string(max_order) +
                                      " elements (raise max_order if the group is that large)");
        id = static_cast<int>(elems.size());
        index.emplace(std::move(k), id);
        elems.push_back(std::move(prod));
      } else {
        id = it->second;
      }
      (*children)[j].push_back(id);
    }
  }
  return elems;
}

}  // namespace

void Group::finish(std::vector<std::vector<int>> gen_children) {
  const int n = order_;
  if (static_cast<int>(table_.size()) != n * n)
    throw std::invalid_argument("Group " + name_ + ": table has " + std::to_string(table_.size()) +
                                " entries, expected order^2 = " + std::to_string(n * n));
  for (int a = 0; a < n; ++a) {
    if (mul(0, a) != a || mul(a, 0) != a)
      throw std::invalid_argument(
          "Group " + name_ + ": element 0 is not the identity for element " + std::to_string(a));
  }
  inverse_.assign(n, -1);
  for (int a = 0; a < n; ++a)
    for (int b = 0; b < n; ++b)
      if (mul(a, b) == 0) inverse_[a] = b;
  for (int a = 0; a < n; ++a)
    if (inverse_[a] < 0 || mul(inverse_[a], a) != 0)
      throw std::invalid_argument("Group " + name_ + ": element " + std::to_string(a) +
                                  " has no two-sided inverse");
  // Breadth-first spanning tree over left multiplication by generators.
  if (gen_children.empty()) {
    gen_children.assign(generators_.size(), std::vector<int>(n));
    for (size_t j = 0; j < generators_.size(); ++j)
      for (int e = 0; e < n; ++e) gen_children[j][e] = mul(generators_[j], e);
  }
  parent_.assign(n, -1);
  parent_gen_.assign(n, -1);
  std::vector<int> order_seen{0};
  std::vector<char> seen(n, 0);
  seen[0] = 1;
  for (size_t head = 0; head < order_seen.size(); ++head) {
    int e = order_seen[head];
    for (size_t j = 0; j < generators_.size(); ++j) {
      int c = gen_children[j][e];
      if (!seen[c]) {
        seen[c] = 1;
        parent_[c] = e;
        parent_gen_[c] = static_cast<int>(j);
        order_seen.push_back(c);
      }
    }
  }
  if (static_cast<int>(order_seen.size()) != n)
    throw std::invalid_argument("Group " + name_ + ": the generators reach only " +
                                std::to_string(order_seen.size()) + " of " + std::to_string(n) +
                                " elements");
  // Renumber in BFS order when needed so that parent(e) < e (close_under already is).
  bool bfs = true;
  for (int i = 0; i < n; ++i) bfs &= order_seen[i] == i;
  if (!bfs) {
    std::vector<int> newid(n);
    for (int i = 0; i < n; ++i) newid[order_seen[i]] = i;
    std::vector<int> t(static_cast<size_t>(n) * n);
    for (int a = 0; a < n; ++a)
      for (int b = 0; b < n; ++b)
        t[static_cast<size_t>(newid[a]) * n + newid[b]] = newid[mul(a, b)];
    table_ = std::move(t);
    for (int& g : generators_) g = newid[g];
    std::vector<int> p(n, -1), pg(n, -1), inv(n);
    for (int a = 0; a < n; ++a) {
      inv[newid[a]] = newid[inverse_[a]];
      if (parent_[a] >= 0) p[newid[a]] = newid[parent_[a]];
      pg[newid[a]] = parent_gen_[a];
    }
    parent_ = p;
    parent_gen_ = pg;
    inverse_ = inv;
    if (!perms_.empty()) {
      auto old = perms_;
      for (int a = 0; a < n; ++a) perms_[newid[a]] = old[a];
    }
    if (!mats_.empty()) {
      auto old = mats_;
      for (int a = 0; a < n; ++a) mats_[newid[a]] = old[a];
    }
  }
  // Associativity on generators (enough: every element is a word in them, and the table came
  // from a faithful action or was checked by from_table's caller).
  for (int g : generators_)
    for (int a = 0; a < n; ++a)
      for (int b = 0; b < n; ++b)
        if (mul(mul(g, a), b) != mul(g, mul(a, b)))
          throw std::invalid_argument("Group " + name_ + ": table is not associative at (" +
                                      element_name(g) + ", " + std::to_string(a) + ", " +
                                      std::to_string(b) + ")");
}

GroupPtr Group::from_permutations(std::string name, const std::vector<std::vector<int>>& gens,
                                  int max_order) {
  if (gens.empty()) throw std::invalid_argument("Group " + name + ": no generators");
  const size_t n = gens[0].size();
  for (size_t j = 0; j < gens.size(); ++j) {
    if (gens[j].size() != n)
      throw std::invalid_argument("Group " + name + ": generator " + std::to_string(j) +
                                  " acts on " + std::to_string(gens[j].size()) +
                                  " points, generator 0 on " + std::to_string(n));
    std::vector<char> seen(n, 0);
    for (int v : gens[j]) {
      if (v < 0 || v >= static_cast<int>(n) || seen[v])
        throw std::invalid_argument("Group " + name + ": generator " + std::to_string(j) +
                                    " is not a permutation of 0.." + std::to_string(n - 1));
      seen[v] = 1;
    }
  }
  std::vector<int> id(n);
  for (size_t i = 0; i < n; ++i) id[i] = static_cast<int>(i);
  // (a*b)[i] = a[b[i]]: apply b first, as for matrices.
  auto mulp = [](const std::vector<int>& a, const std::vector<int>& b) {
    std::vector<int> r(b.size());
    for (size_t i = 0; i < b.size(); ++i) r[i] = a[b[i]];
    return r;
  };
  std::vector<std::vector<int>> children;
  auto elems = close_under<std::vector<int>>(
      name, id, gens, max_order, mulp, [](const std::vector<int>& v) { return v; }, &children);
  auto g = std::shared_ptr<Group>(new Group());
  g->name_ = std::move(name);
  g->order_ = static_cast<int>(elems.size());
  std::map<std::vector<int>, int> index;
  for (int i = 0; i < g->order_; ++i) index[elems[i]] = i;
  g->table_.resize(static_cast<size_t>(g->order_) * g->order_);
  for (int a = 0; a < g->order_; ++a)
    for (int b = 0; b < g->order_; ++b)
      g->table_[static_cast<size_t>(a) * g->order_ + b] = index.at(mulp(elems[a], elems[b]));
  for (auto& gen : gens) g->generators_.push_back(index.at(gen));
  g->perms_ = elems;
  g->defining_dim_ = static_cast<int>(n);
  g->finish(children);
  return g;
}

GroupPtr Group::from_matrices(std::string name, const std::vector<Eigen::MatrixXd>& gens,
                              int max_order) {
  if (gens.empty()) throw std::invalid_argument("Group " + name + ": no generators");
  const Eigen::Index n = gens[0].rows();
  for (size_t j = 0; j < gens.size(); ++j)
    if (gens[j].rows() != n || gens[j].cols() != n)
      throw std::invalid_argument("Group " + name + ": generator " + std::to_string(j) + " is " +
                                  std::to_string(gens[j].rows()) + "x" +
                                  std::to_string(gens[j].cols()) + ", expected " +
                                  std::to_string(n) + "x" + std::to_string(n));
  auto key = [](const Eigen::MatrixXd& m) {
    std::vector<long long> k(m.size());
    for (Eigen::Index i = 0; i < m.size(); ++i) k[i] = std::llround(m.data()[i] * 1e9);
    return k;
  };
  auto mulm = [](const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
    return Eigen::MatrixXd(a * b);
  };
  std::vector<std::vector<int>> children;
  auto elems = close_under<Eigen::MatrixXd>(name, Eigen::MatrixXd::Identity(n, n), gens, max_order,
                                            mulm, key, &children);
  auto g = std::shared_ptr<Group>(new Group());
  g->name_ = std::move(name);
  g->order_ = static_cast<int>(elems.size());
  std::map<std::vector<long long>, int> index;
  for (int i = 0; i < g->order_; ++i) index[key(elems[i])] = i;
  g->table_.resize(static_cast<size_t>(g->order_) * g->order_);
  for (int a = 0; a < g->order_; ++a)
    for (int b = 0; b < g->order_; ++b) {
      auto it = index.find(key(elems[a] * elems[b]));
      if (it == index.end())
        throw std::invalid_argument(
            "Group " + g->name_ + ": products drift numerically (a product of elements " +
            std::to_string(a) + " and " + std::to_string(b) + " matches no element to 1e-9)");
      g->table_[static_cast<size_t>(a) * g->order_ + b] = it->second;
    }
  for (auto& gen : gens) g->generators_.push_back(index.at(key(gen)));
  g->mats_ = elems;
  g->defining_dim_ = static_cast<int>(n);
  g->finish(children);
  return g;
}

GroupPtr Group::from_table(std::string name, int order, std::vector<int> table,
                           std::vector<int> generators) {
  auto g = std::shared_ptr<Group>(new Group());
  g->name_ = std::move(name);
  g->order_ = order;
  for (int v : table)
    if (v < 0 || v >= order)
      throw std::invalid_argument("Group " + g->name_ + ": table entry " + std::to_string(v) +
                                  " is not an element index 0.." + std::to_string(order - 1));
  for (int v : generators)
    if (v < 0 || v >= order)
      throw std::invalid_argument("Group " + g->name_ + ": generator index " + std::to_string(v) +
                                  " out of range");
  g->table_ = std::move(table);
  g->generators_ = std::move(generators);
  g->finish({});
  return g;
}

std::string Group::element_name(int e) const {
  if (e == 0) return "e";
  std::string s;
  for (int x = e; x != 0; x = parent_[x]) {
    if (!s.empty()) s += "*";
    s += cat("s", parent_gen_[x]);
  }
  return s + " (element " + std::to_string(e) + ")";
}

int Group::element_order(int e) const {
  int k = 1;
  for (int x = e; x != 0; x = mul(e, x)) ++k;
  return k;
}

GroupPtr cyclic(int n) {
  if (n < 1) throw std::invalid_argument("cyclic: n = " + std::to_string(n) + " must be >= 1");
  std::vector<int> rot(n);
  for (int i = 0; i < n; ++i) rot[i] = (i + 1) % n;
  return Group::from_permutations(cat("C", n), {rot});
}

GroupPtr c2() { return cyclic(2); }

GroupPtr dihedral(int n) {
  if (n < 2) throw std::invalid_argument("dihedral: n = " + std::to_string(n) + " must be >= 2");
  std::vector<int> rot(n), ref(n);
  for (int i = 0; i < n; ++i) {
    rot[i] = (i + 1) % n;
    ref[i] = (n - i) % n;
  }
  if (n == 2) {  // D2 = Klein four: act on 4 points so the action is faithful
    return Group::from_permutations("D2", {{1, 0, 3, 2}, {2, 3, 0, 1}});
  }
  return Group::from_permutations(cat("D", n), {rot, ref});
}

GroupPtr klein_four() { return Group::from_permutations("K4", {{1, 0, 3, 2}, {2, 3, 0, 1}}); }

GroupPtr symmetric(int n) {
  if (n < 2) throw std::invalid_argument("symmetric: n = " + std::to_string(n) + " must be >= 2");
  std::vector<int> t(n), c(n);
  for (int i = 0; i < n; ++i) {
    t[i] = i;
    c[i] = (i + 1) % n;
  }
  std::swap(t[0], t[1]);
  if (n == 2) return Group::from_permutations("S2", {t});
  return Group::from_permutations(cat("S", n), {t, c});
}

GroupPtr direct_product(const GroupPtr& a, const GroupPtr& b) {
  const int na = a->order(), nb = b->order(), n = na * nb;
  std::vector<int> table(static_cast<size_t>(n) * n);
  for (int a1 = 0; a1 < na; ++a1)
    for (int b1 = 0; b1 < nb; ++b1)
      for (int a2 = 0; a2 < na; ++a2)
        for (int b2 = 0; b2 < nb; ++b2)
          table[static_cast<size_t>(a1 * nb + b1) * n + (a2 * nb + b2)] =
              a->mul(a1, a2) * nb + b->mul(b1, b2);
  std::vector<int> gens;
  for (int g : a->generators()) gens.push_back(g * nb);
  for (int g : b->generators()) gens.push_back(g);
  return Group::from_table(a->name() + "x" + b->name(), n, std::move(table), std::move(gens));
}

GroupPtr group_by_name(const std::string& name, int max_order) {
  auto too_large = [&](const std::string& what, int64_t order) {
    if (order > max_order)
      throw std::invalid_argument("group '" + name + "': " + what + " has order " +
                                  std::to_string(order) + ", above the limit of " +
                                  std::to_string(max_order) + " (--max-order)");
  };
  if (std::count(name.begin(), name.end(), 'x') > 15)
    throw std::invalid_argument("group '" + name.substr(0, 40) + (name.size() > 40 ? "..." : "") +
                                "': more than 16 factors");
  auto x = name.find('x');
  if (x != std::string::npos) {
    GroupPtr a = group_by_name(name.substr(0, x), max_order);
    GroupPtr b = group_by_name(name.substr(x + 1), max_order);
    too_large("the product", int64_t(a->order()) * b->order());
    return direct_product(a, b);
  }
  if (name == "K4" || name == "Klein" || name == "V4") return klein_four();
  // The order: decimal digits only (no sign, no spaces), at most 9 of them.
  auto number = [&](size_t from) {
    if (from >= name.size()) throw std::invalid_argument("group '" + name + "': missing order");
    const std::string digits = name.substr(from);
    if (digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos)
      throw std::invalid_argument("group '" + name + "': '" + digits + "' is not a number");
    return std::stoi(digits);
  };
  if (!name.empty() && name[0] == 'C') {
    const int n = number(1);
    too_large(name, n);
    return cyclic(n);
  }
  if (!name.empty() && name[0] == 'D') {
    const int n = number(1);
    too_large(name, 2 * int64_t(n));
    return dihedral(n);
  }
  if (!name.empty() && name[0] == 'S') {
    const int n = number(1);
    int64_t factorial = 1;  // n!, exact up to 20!, saturated above
    for (int k = 2; k <= n && factorial < INT64_MAX; ++k)
      factorial = factorial > INT64_MAX / k ? INT64_MAX : factorial * k;
    too_large(name + " (" + std::to_string(n) + "!" + (n > 20 ? " > 2^63)" : ")"), factorial);
    return symmetric(n);
  }
  throw std::invalid_argument("group '" + name +
                              "': unknown; use C<n>, D<n>, K4, S<n> or products like C2xC2");
}

}  // namespace symflow::eq
