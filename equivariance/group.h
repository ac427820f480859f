// Finite groups given by generators.
//
// A Group is built once from generators (permutations, orthogonal matrices, or a multiplication
// table) and then holds its elements 0..order-1, the multiplication table, the inverses, and a
// breadth-first spanning tree over the generators: every element e != identity is
// gen(parent_generator(e)) * parent(e). Representations use that tree to build every element's
// matrix from the generator images, and error messages name elements by the word it gives
// (e.g. "s0*s1*s0").
//
// Element 0 is always the identity. Groups are immutable and shared: pass GroupPtr around.
#pragma once

#include <Eigen/Dense>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace symflow::eq {

class Group;
using GroupPtr = std::shared_ptr<const Group>;

struct IrrepSet;  // irreps.h; computed lazily and cached per group

class Group {
 public:
  // The largest group the generator closures will build unless told otherwise.
  static constexpr int kDefaultMaxOrder = 5000;

  // Closes the permutations (each of size n, perm[i] = image of i) under composition.
  // Throws std::invalid_argument if a generator is not a permutation, the sizes differ, or the
  // closure exceeds max_order elements.
  static GroupPtr from_permutations(std::string name, const std::vector<std::vector<int>>& gens,
                                    int max_order = kDefaultMaxOrder);
  // Closes the square matrices under multiplication (entries compared to 1e-9).
  static GroupPtr from_matrices(std::string name, const std::vector<Eigen::MatrixXd>& gens,
                                int max_order = kDefaultMaxOrder);
  // From a full multiplication table (table[a * n + b] = index of a*b, element 0 the identity)
  // and the indices of the generators. Checks the group axioms.
  static GroupPtr from_table(std::string name, int order, std::vector<int> table,
                             std::vector<int> generators);

  const std::string& name() const { return name_; }
  int order() const { return order_; }
  int identity() const { return 0; }
  int mul(int a, int b) const { return table_[static_cast<size_t>(a) * order_ + b]; }
  int inv(int a) const { return inverse_[a]; }
  int num_generators() const { return static_cast<int>(generators_.size()); }
  // Element index of generator j.
  int generator(int j) const { return generators_[j]; }
  const std::vector<int>& generators() const { return generators_; }
  // Spanning tree: element e (e != 0) equals generator(parent_generator(e)) * parent(e).
  // Elements are numbered in breadth-first order, so parent(e) < e.
  int parent(int e) const { return parent_[e]; }
  int parent_generator(int e) const { return parent_gen_[e]; }
  // A word for element e in the generators s0, s1, ...: "e" for the identity.
  std::string element_name(int e) const;
  // The order of element e (smallest k >= 1 with e^k = identity).
  int element_order(int e) const;
  // The matrices the group was built from (identity-first, one per element): the permutation
  // matrices for from_permutations, the given matrices for from_matrices, the regular
  // representation's permutation matrices for from_table. Its dimension is defining_dim().
  int defining_dim() const { return defining_dim_; }
  // Permutation images of every element in the defining permutation action, when the group was
  // built from permutations (empty otherwise).
  const std::vector<std::vector<int>>& defining_permutations() const { return perms_; }
  const std::vector<Eigen::MatrixXd>& defining_matrices() const { return mats_; }

  // Cache slot for irreps.h (computed once per group, thread-safe).
  const IrrepSet& irreps() const;

 private:
  Group() = default;
  void finish(std::vector<std::vector<int>> gen_children);  // inverses, tree, checks

  std::string name_;
  int order_ = 0;
  std::vector<int> table_;       // order x order, row-major
  std::vector<int> inverse_;     // order
  std::vector<int> generators_;  // element index of each generator
  std::vector<int> parent_, parent_gen_;
  int defining_dim_ = 0;
  std::vector<std::vector<int>> perms_;
  std::vector<Eigen::MatrixXd> mats_;

  mutable std::once_flag irreps_once_;
  mutable std::shared_ptr<const IrrepSet> irreps_;
};

// Built-in groups. Generators are documented per function; s0, s1, ... in element names.
GroupPtr cyclic(int n);     // C_n: s0 = rotation by 2 pi / n (as an n-cycle permutation)
GroupPtr c2();              // C_2 = {e, g_r}: s0 = g_r
GroupPtr dihedral(int n);   // D_n of order 2n acting on n points: s0 = rotation, s1 = reflection
GroupPtr klein_four();      // C2 x C2 acting on 4 points: s0 = (01)(23), s1 = (02)(13)
GroupPtr symmetric(int n);  // S_n: s0 = (0 1), s1 = (0 1 ... n-1)
GroupPtr direct_product(const GroupPtr& a, const GroupPtr& b);  // generators of a, then of b

// Parses a group name: "C2", "C<n>", "D<n>", "K4" (or "Klein"), "S<n>", and direct products
// joined by 'x' ("C2xC2", "D4xC2"). Throws std::invalid_argument naming the bad part, or a group
// (or factor) of more than max_order elements before building it.
GroupPtr group_by_name(const std::string& name, int max_order = Group::kDefaultMaxOrder);

}  // namespace symflow::eq
