#include "equivariance/representation.h"

#include <atomic>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace symflow::eq {
namespace {

std::atomic<uint64_t> g_next_id{1};

std::string where(const Representation& r) {
  return "representation '" + r.name() + "' of " + (r.group() ? r.group()->name() : "?");
}

}  // namespace

void Representation::finish() {
  id_ = g_next_id.fetch_add(1);
  const int n = group_->order();
  chi_.resize(n);
  for (int g = 0; g < n; ++g) {
    double t = 0;
    if (is_signed_perm()) {
      const SignedPerm& p = perms_[g];
      for (int i = 0; i < dim_; ++i)
        if (p.perm[i] == i) t += p.sign[i];
    } else {
      t = (*mats_p_)[g].trace();
    }
    chi_[g] = t;
  }
}

Representation Representation::from_generators(GroupPtr group,
                                               const std::vector<Eigen::MatrixXd>& gen_images,
                                               std::string name) {
  Representation r;
  r.group_ = std::move(group);
  r.name_ = std::move(name);
  const Group& G = *r.group_;
  if (static_cast<int>(gen_images.size()) != G.num_generators())
    throw std::invalid_argument(where(r) + ": " + std::to_string(gen_images.size()) +
                                " generator images for a group with " +
                                std::to_string(G.num_generators()) + " generators");
  r.dim_ = gen_images.empty() ? 1 : static_cast<int>(gen_images[0].rows());
  const int d = r.dim_;
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(d, d);
  for (size_t j = 0; j < gen_images.size(); ++j) {
    const auto& M = gen_images[j];
    if (M.rows() != d || M.cols() != d)
      throw std::invalid_argument(where(r) + ": image of generator s" + std::to_string(j) + " is " +
                                  std::to_string(M.rows()) + "x" + std::to_string(M.cols()) +
                                  ", expected " + std::to_string(d) + "x" + std::to_string(d));
    double err = (M.transpose() * M - I).cwiseAbs().maxCoeff();
    if (!(err <= kCheckTol))
      throw std::invalid_argument(where(r) + ": image of generator s" + std::to_string(j) +
                                  " is not orthogonal (max |R^T R - I| = " + std::to_string(err) +
                                  ")");
  }
  auto mats = std::make_shared<std::vector<Eigen::MatrixXd>>(G.order());
  (*mats)[0] = I;
  for (int e = 1; e < G.order(); ++e)
    (*mats)[e] = gen_images[G.parent_generator(e)] * (*mats)[G.parent(e)];
  // Homomorphism: rho(s_j) rho(x) = rho(s_j x) for every generator and element, and the tree
  // reproduces each given generator image. By induction this gives rho(ab) = rho(a) rho(b).
  for (int j = 0; j < G.num_generators(); ++j) {
    double err = ((*mats)[G.generator(j)] - gen_images[j]).cwiseAbs().maxCoeff();
    if (!(err <= kCheckTol))
      throw std::invalid_argument(
          where(r) + ": not a homomorphism: the image of generator s" + std::to_string(j) +
          " differs from rho(" + G.element_name(G.generator(j)) +
          ") built from the other generators (max error " + std::to_string(err) + ")");
    for (int x = 0; x < G.order(); ++x) {
      double e2 =
          (gen_images[j] * (*mats)[x] - (*mats)[G.mul(G.generator(j), x)]).cwiseAbs().maxCoeff();
      if (!(e2 <= kCheckTol))
        throw std::invalid_argument(where(r) + ": not a homomorphism: rho(s" + std::to_string(j) +
                                    ") rho(" + G.element_name(x) + ") != rho(" +
                                    G.element_name(G.mul(G.generator(j), x)) + ") (max error " +
                                    std::to_string(e2) + ")");
    }
  }
  r.mats_p_ = std::move(mats);
  r.finish();
  return r;
}

Representation Representation::from_signed_perms(GroupPtr group,
                                                 const std::vector<SignedPerm>& gen_images,
                                                 std::string name) {
  Representation r;
  r.group_ = std::move(group);
  r.name_ = std::move(name);
  const Group& G = *r.group_;
  if (static_cast<int>(gen_images.size()) != G.num_generators())
    throw std::invalid_argument(where(r) + ": " + std::to_string(gen_images.size()) +
                                " generator images for a group with " +
                                std::to_string(G.num_generators()) + " generators");
  if (gen_images.empty()) throw std::invalid_argument(where(r) + ": group has no generators");
  r.dim_ = gen_images[0].size();
  for (size_t j = 0; j < gen_images.size(); ++j) {
    gen_images[j].validate(where(r) + ", image of generator s" + std::to_string(j));
    if (gen_images[j].size() != r.dim_)
      throw std::invalid_argument(where(r) + ": image of generator s" + std::to_string(j) +
                                  " has size " + std::to_string(gen_images[j].size()) +
                                  ", generator s0 has " + std::to_string(r.dim_));
  }
  r.perms_.resize(G.order());
  r.perms_[0] = SignedPerm::identity(r.dim_);
  for (int e = 1; e < G.order(); ++e)
    r.perms_[e] = gen_images[G.parent_generator(e)].compose(r.perms_[G.parent(e)]);
  for (int j = 0; j < G.num_generators(); ++j) {
    if (!(r.perms_[G.generator(j)] == gen_images[j]))
      throw std::invalid_argument(where(r) + ": not a homomorphism: the image of generator s" +
                                  std::to_string(j) + " differs from rho(" +
                                  G.element_name(G.generator(j)) +
                                  ") built from the other generators");
    for (int x = 0; x < G.order(); ++x)
      if (!(gen_images[j].compose(r.perms_[x]) == r.perms_[G.mul(G.generator(j), x)]))
        throw std::invalid_argument(where(r) + ": not a homomorphism: rho(s" + std::to_string(j) +
                                    ") rho(" + G.element_name(x) + ") != rho(" +
                                    G.element_name(G.mul(G.generator(j), x)) + ")");
  }
  r.finish();
  return r;
}

bool Representation::is_permutation() const {
  if (!is_signed_perm()) return false;
  for (const auto& p : perms_)
    for (auto s : p.sign)
      if (s != 1) return false;
  return true;
}

const SignedPerm& Representation::signed_perm(int g) const {
  if (!is_signed_perm())
    throw std::logic_error(where(*this) + " is stored densely, not as signed permutations");
  return perms_.at(g);
}

Eigen::MatrixXd Representation::matrix(int g) const {
  if (!is_signed_perm()) return (*mats_p_).at(g);
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(dim_, dim_);
  const SignedPerm& p = perms_.at(g);
  for (int i = 0; i < dim_; ++i) M(i, p.perm[i]) = p.sign[i];
  return M;
}

void Representation::apply(int g, const double* x, double* y) const {
  if (is_signed_perm()) {
    perms_[g].apply(x, y);
  } else {
    Eigen::Map<Eigen::VectorXd>(y, dim_) =
        (*mats_p_)[g] * Eigen::Map<const Eigen::VectorXd>(x, dim_);
  }
}

void Representation::apply(int g, const float* x, float* y) const {
  if (is_signed_perm()) {
    perms_[g].apply(x, y);
  } else {
    const Eigen::MatrixXd& M = (*mats_p_)[g];
    for (int i = 0; i < dim_; ++i) {
      double s = 0;
      for (int j = 0; j < dim_; ++j) s += M(i, j) * x[j];
      y[i] = static_cast<float>(s);
    }
  }
}

Eigen::MatrixXd Representation::apply(int g, const Eigen::MatrixXd& X) const {
  if (X.rows() != dim_)
    throw std::invalid_argument(where(*this) + ": apply to a matrix with " +
                                std::to_string(X.rows()) + " rows, expected " +
                                std::to_string(dim_));
  if (!is_signed_perm()) return (*mats_p_)[g] * X;
  Eigen::MatrixXd Y(X.rows(), X.cols());
  const SignedPerm& p = perms_[g];
  for (int i = 0; i < dim_; ++i) Y.row(i) = double(p.sign[i]) * X.row(p.perm[i]);
  return Y;
}

double Representation::character_inner(const Representation& a, const Representation& b) {
  if (a.group() != b.group())
    throw std::invalid_argument("character_inner: '" + a.name() + "' and '" + b.name() +
                                "' belong to different groups");
  return a.character().dot(b.character()) / a.group()->order();
}

// ---- Builders ------------------------------------------------------------------------------

Representation trivial(const GroupPtr& g, int dim) {
  std::vector<SignedPerm> gens(g->num_generators(), SignedPerm::identity(dim));
  return Representation::from_signed_perms(g, gens,
                                           dim == 1 ? "trivial" : "trivial^" + std::to_string(dim));
}

Representation one_dimensional(const GroupPtr& g, const std::vector<int>& generator_signs,
                               std::string name) {
  if (static_cast<int>(generator_signs.size()) != g->num_generators())
    throw std::invalid_argument("one_dimensional: " + std::to_string(generator_signs.size()) +
                                " signs for " + std::to_string(g->num_generators()) +
                                " generators of " + g->name());
  std::vector<SignedPerm> gens;
  for (int s : generator_signs) {
    SignedPerm p = SignedPerm::identity(1);
    p.sign[0] = static_cast<int8_t>(s);
    gens.push_back(p);
  }
  return Representation::from_signed_perms(g, gens, std::move(name));
}

Representation sign(const GroupPtr& g) {
  if (g->num_generators() != 1)
    throw std::invalid_argument("sign: group " + g->name() + " has " +
                                std::to_string(g->num_generators()) +
                                " generators; use one_dimensional() with one sign per generator");
  return one_dimensional(g, {-1}, "sign");
}

Representation regular(const GroupPtr& g) {
  const int n = g->order();
  std::vector<SignedPerm> gens;
  for (int s : g->generators()) {
    SignedPerm p = SignedPerm::identity(n);
    // rho(s) e_h = e_{s h}: output entry i reads input entry s^{-1} i.
    for (int i = 0; i < n; ++i) p.perm[i] = g->mul(g->inv(s), i);
    gens.push_back(p);
  }
  return Representation::from_signed_perms(g, gens, "regular");
}

Representation permutation(const GroupPtr& g, const std::vector<std::vector<int>>& gen_perms,
                           std::string name) {
  std::vector<SignedPerm> gens;
  for (size_t j = 0; j < gen_perms.size(); ++j) {
    const auto& s = gen_perms[j];
    SignedPerm p = SignedPerm::identity(static_cast<int>(s.size()));
    // The matrix sends e_i to e_{s(i)}: output entry s(i) reads input entry i.
    for (size_t i = 0; i < s.size(); ++i) {
      if (s[i] < 0 || s[i] >= static_cast<int>(s.size()))
        throw std::invalid_argument("permutation '" + name + "': generator " + std::to_string(j) +
                                    " sends " + std::to_string(i) + " to " + std::to_string(s[i]));
      p.perm[s[i]] = static_cast<int>(i);
    }
    gens.push_back(p);
  }
  return Representation::from_signed_perms(g, gens, std::move(name));
}

Representation defining(const GroupPtr& g) {
  if (!g->defining_permutations().empty()) {
    std::vector<std::vector<int>> gens;
    for (int s : g->generators()) gens.push_back(g->defining_permutations()[s]);
    return permutation(g, gens, "defining");
  }
  if (!g->defining_matrices().empty()) {
    std::vector<Eigen::MatrixXd> gens;
    for (int s : g->generators()) gens.push_back(g->defining_matrices()[s]);
    return Representation::from_generators(g, gens, "defining");
  }
  return regular(g);
}

Representation signed_permutation(const GroupPtr& g, const std::vector<SignedPerm>& gen_images,
                                  std::string name) {
  return Representation::from_signed_perms(g, gen_images, std::move(name));
}

Representation direct_sum(const std::vector<Representation>& reps) {
  if (reps.empty()) throw std::invalid_argument("direct_sum: no representations");
  const GroupPtr& G = reps[0].group();
  bool all_sp = true;
  std::string name;
  int64_t dim64 = 0;
  for (const auto& r : reps) {
    if (r.group() != G)
      throw std::invalid_argument("direct_sum: '" + r.name() + "' belongs to " + r.group()->name() +
                                  ", '" + reps[0].name() + "' to " + G->name());
    all_sp &= r.is_signed_perm();
    name += (name.empty() ? "" : "+") + r.name();
    dim64 += r.dim();
    if (dim64 > std::numeric_limits<int>::max())
      throw std::invalid_argument("direct_sum: the dimension exceeds " +
                                  std::to_string(std::numeric_limits<int>::max()));
  }
  const int dim = static_cast<int>(dim64);
  const int ng = G->num_generators();
  if (all_sp) {
    std::vector<SignedPerm> gens(ng);
    for (int j = 0; j < ng; ++j) {
      int off = 0;
      for (const auto& r : reps) {
        const SignedPerm& p = r.signed_perm(G->generator(j));
        for (int i = 0; i < r.dim(); ++i) {
          gens[j].perm.push_back(p.perm[i] + off);
          gens[j].sign.push_back(p.sign[i]);
        }
        off += r.dim();
      }
    }
    return Representation::from_signed_perms(G, gens, name);
  }
  std::vector<Eigen::MatrixXd> gens(ng, Eigen::MatrixXd::Zero(dim, dim));
  for (int j = 0; j < ng; ++j) {
    int off = 0;
    for (const auto& r : reps) {
      gens[j].block(off, off, r.dim(), r.dim()) = r.matrix(G->generator(j));
      off += r.dim();
    }
  }
  return Representation::from_generators(G, gens, name);
}

Representation direct_sum(const Representation& a, const Representation& b) {
  return direct_sum(std::vector<Representation>{a, b});
}

Representation multiple(const Representation& a, int k) {
  if (k < 1) throw std::invalid_argument("multiple: '" + a.name() + "'^" + std::to_string(k));
  Representation r = direct_sum(std::vector<Representation>(k, a));
  return k == 1 ? r : r.renamed(a.name() + "^" + std::to_string(k));
}

Representation tensor(const Representation& a, const Representation& b) {
  if (a.group() != b.group())
    throw std::invalid_argument("tensor: '" + a.name() + "' and '" + b.name() +
                                "' belong to different groups");
  if (int64_t(a.dim()) * b.dim() > std::numeric_limits<int>::max())
    throw std::invalid_argument("tensor: '" + a.name() + "' * '" + b.name() + "' has dimension " +
                                std::to_string(int64_t(a.dim()) * b.dim()) + ", above " +
                                std::to_string(std::numeric_limits<int>::max()));
  const GroupPtr& G = a.group();
  std::string name = "(" + a.name() + ")*(" + b.name() + ")";
  const int ng = G->num_generators();
  if (a.is_signed_perm() && b.is_signed_perm()) {
    std::vector<SignedPerm> gens(ng);
    for (int j = 0; j < ng; ++j) {
      const SignedPerm& pa = a.signed_perm(G->generator(j));
      const SignedPerm& pb = b.signed_perm(G->generator(j));
      for (int i = 0; i < a.dim(); ++i)
        for (int k = 0; k < b.dim(); ++k) {
          gens[j].perm.push_back(pa.perm[i] * b.dim() + pb.perm[k]);
          gens[j].sign.push_back(static_cast<int8_t>(pa.sign[i] * pb.sign[k]));
        }
    }
    return Representation::from_signed_perms(G, gens, name);
  }
  std::vector<Eigen::MatrixXd> gens(ng);
  for (int j = 0; j < ng; ++j) {
    Eigen::MatrixXd A = a.matrix(G->generator(j)), B = b.matrix(G->generator(j));
    Eigen::MatrixXd K(A.rows() * B.rows(), A.cols() * B.cols());
    for (Eigen::Index r = 0; r < A.rows(); ++r)
      for (Eigen::Index c = 0; c < A.cols(); ++c)
        K.block(r * B.rows(), c * B.cols(), B.rows(), B.cols()) = A(r, c) * B;
    gens[j] = K;
  }
  return Representation::from_generators(G, gens, name);
}

Representation change_basis(const Representation& a, const Eigen::MatrixXd& Q, std::string name) {
  if (Q.rows() != a.dim() || Q.cols() != a.dim())
    throw std::invalid_argument("change_basis of '" + a.name() + "': Q is " +
                                std::to_string(Q.rows()) + "x" + std::to_string(Q.cols()) +
                                ", expected " + std::to_string(a.dim()) + "x" +
                                std::to_string(a.dim()));
  return restrict_to(a, Q, std::move(name));
}

Representation restrict_to(const Representation& a, const Eigen::MatrixXd& Q, std::string name) {
  const GroupPtr& G = a.group();
  if (Q.rows() != a.dim())
    throw std::invalid_argument("restrict_to of '" + a.name() + "': Q has " +
                                std::to_string(Q.rows()) + " rows, expected " +
                                std::to_string(a.dim()));
  std::vector<Eigen::MatrixXd> gens;
  for (int j = 0; j < G->num_generators(); ++j) {
    Eigen::MatrixXd RQ = a.apply(G->generator(j), Q);
    Eigen::MatrixXd M = Q.transpose() * RQ;
    double err = (RQ - Q * M).cwiseAbs().maxCoeff();
    if (!(err <= 1e-7))
      throw std::invalid_argument("restrict_to of '" + a.name() +
                                  "': the subspace is not invariant "
                                  "under generator s" +
                                  std::to_string(j) + " (residual " + std::to_string(err) + ")");
    gens.push_back(M);
  }
  return Representation::from_generators(G, gens, std::move(name));
}

double equivariance_residual(const Representation& in, const Representation& out,
                             const Eigen::MatrixXd& W) {
  const GroupPtr& G = in.group();
  double m = 0;
  for (int s : G->generators()) {
    Eigen::MatrixXd L = out.apply(s, W);
    // W rho_in(s) = (rho_in(s)^T W^T)^T and rho_in(s)^T = rho_in(s^-1).
    Eigen::MatrixXd R = in.apply(G->inv(s), W.transpose()).transpose();
    m = std::max(m, (L - R).cwiseAbs().maxCoeff());
  }
  return m;
}

}  // namespace symflow::eq
