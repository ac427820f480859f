// Orthogonal representations of a finite group.
//
// A Representation assigns every element g of its group an orthogonal matrix rho(g) (dim x dim)
// with rho(a b) = rho(a) rho(b). It is built from the images of the group's generators; every
// other element's matrix follows from the group's spanning tree, and construction checks that the
// result is a homomorphism and orthogonal, naming the offending element when it is not.
//
// Two storage forms: dense matrices, or (for permutation-like representations such as the regular
// representation, its multiples and the reflections of tasks) signed permutations, stored as such
// so that dimensions of thousands cost O(dim) per element.
//
// Representations are immutable; copies share their data. id() identifies the data, so caches
// (the commutant cache) key on it.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "equivariance/group.h"
#include "equivariance/signed_perm.h"

namespace symflow::eq {

class Representation {
 public:
  // Orthogonality / homomorphism tolerance of the construction checks (max abs entry error).
  static constexpr double kCheckTol = 1e-9;

  Representation() = default;

  // From dense generator images (gen_images[j] is rho(s_j), dim x dim).
  static Representation from_generators(GroupPtr group,
                                        const std::vector<Eigen::MatrixXd>& gen_images,
                                        std::string name);
  // From signed-permutation generator images (all of the same size).
  static Representation from_signed_perms(GroupPtr group, const std::vector<SignedPerm>& gen_images,
                                          std::string name);

  const GroupPtr& group() const { return group_; }
  int dim() const { return dim_; }
  const std::string& name() const { return name_; }
  uint64_t id() const { return id_; }
  bool valid() const { return group_ != nullptr; }
  // The same representation (same data and id) under another name.
  Representation renamed(std::string name) const {
    Representation r(*this);
    r.name_ = std::move(name);
    return r;
  }

  // True if stored as signed permutations; is_permutation() if moreover every sign is +1 (then
  // pointwise nonlinearities commute with every rho(g)).
  bool is_signed_perm() const { return !perms_.empty(); }
  bool is_permutation() const;
  const SignedPerm& signed_perm(int g) const;  // throws unless is_signed_perm()

  // rho(g) as a dense dim x dim matrix.
  Eigen::MatrixXd matrix(int g) const;
  // y = rho(g) x for x of size dim (no aliasing).
  void apply(int g, const double* x, double* y) const;
  void apply(int g, const float* x, float* y) const;
  // Y = rho(g) X for X of shape (dim x k), column-major Eigen.
  Eigen::MatrixXd apply(int g, const Eigen::MatrixXd& X) const;

  // chi(g) = trace rho(g) for every element.
  const Eigen::VectorXd& character() const { return chi_; }
  // (1/|G|) sum_g chi_a(g) chi_b(g): the dimension of the space of equivariant maps a -> b.
  static double character_inner(const Representation& a, const Representation& b);

 private:
  void finish();  // characters, checks, id
  GroupPtr group_;
  int dim_ = 0;
  std::string name_;
  uint64_t id_ = 0;
  std::shared_ptr<const std::vector<Eigen::MatrixXd>> mats_p_;  // dense, one per element
  std::vector<SignedPerm> perms_;                               // or signed perms, one per element
  Eigen::VectorXd chi_;
};

// ---- Builders ------------------------------------------------------------------------------
Representation trivial(const GroupPtr& g, int dim = 1);
// The sign representation of C2 (s0 -> -1). For other groups give one sign per generator.
Representation sign(const GroupPtr& g);
Representation one_dimensional(const GroupPtr& g, const std::vector<int>& generator_signs,
                               std::string name);
// The regular representation: rho(g) e_h = e_{g h} (a permutation of |G| basis vectors).
Representation regular(const GroupPtr& g);
// The defining representation: permutation matrices if the group came from permutations, the
// given matrices if from matrices, else the regular representation.
Representation defining(const GroupPtr& g);
Representation permutation(const GroupPtr& g, const std::vector<std::vector<int>>& gen_perms,
                           std::string name = "perm");
Representation signed_permutation(const GroupPtr& g, const std::vector<SignedPerm>& gen_images,
                                  std::string name = "signed_perm");
Representation direct_sum(const Representation& a, const Representation& b);
Representation direct_sum(const std::vector<Representation>& reps);
Representation multiple(const Representation& a, int k);  // a ⊕ a ⊕ ... (k times)
// (a ⊗ b)(g) = kron(a(g), b(g)); index i_a * dim_b + i_b.
Representation tensor(const Representation& a, const Representation& b);
// Q^T rho(g) Q for an orthogonal Q (dim x dim): the same representation in another basis.
Representation change_basis(const Representation& a, const Eigen::MatrixXd& Q, std::string name);
// rho restricted to the span of the orthonormal columns of Q (dim x k); Q's span must be
// invariant (checked).
Representation restrict_to(const Representation& a, const Eigen::MatrixXd& Q, std::string name);

// Max over generators of |rho_out(s) W - W rho_in(s)| (W is dim_out x dim_in).
double equivariance_residual(const Representation& in, const Representation& out,
                             const Eigen::MatrixXd& W);

}  // namespace symflow::eq
