#include "equivariance/irreps.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <random>
#include <stdexcept>

#include "equivariance/commutant.h"

namespace symflow::eq {
namespace {

// (1/|G|) sum chi(g)^2 and (1/|G|) sum chi(g^2) of a character.
std::pair<double, double> character_invariants(const Group& G, const Eigen::VectorXd& chi) {
  double e = 0, fs = 0;
  for (int g = 0; g < G.order(); ++g) {
    e += chi[g] * chi[g];
    fs += chi[G.mul(g, g)];
  }
  return {e / G.order(), fs / G.order()};
}

bool is_irreducible_signature(double e, double fs, IrrepType* type) {
  auto near = [](double a, double b) { return std::abs(a - b) < 1e-6; };
  if (near(e, 1) && near(fs, 1)) {
    *type = IrrepType::kReal;
    return true;
  }
  if (near(e, 2) && near(fs, 0)) {
    *type = IrrepType::kComplex;
    return true;
  }
  if (near(e, 4) && near(fs, -2)) {
    *type = IrrepType::kQuaternionic;
    return true;
  }
  return false;
}

// Orthonormal basis of End_G(D) whose first element is I / sqrt(d).
std::vector<Eigen::MatrixXd> endomorphism_basis(const Representation& D) {
  const int d = D.dim();
  Eigen::MatrixXd N = dense_commutant_nullspace(D, D);  // d*d x e, orthonormal columns
  std::vector<Eigen::MatrixXd> basis;
  Eigen::MatrixXd eye = Eigen::MatrixXd::Identity(d, d) / std::sqrt(double(d));
  Eigen::VectorXd id = Eigen::Map<const Eigen::VectorXd>(eye.data(), d * d);
  std::vector<Eigen::VectorXd> cols{id};
  for (Eigen::Index k = 0; k < N.cols() && static_cast<Eigen::Index>(cols.size()) < N.cols(); ++k) {
    Eigen::VectorXd v = N.col(k);
    for (const auto& c : cols) v -= c.dot(v) * c;
    for (const auto& c : cols) v -= c.dot(v) * c;  // twice for stability
    if (v.norm() > 1e-6) cols.push_back(v / v.norm());
  }
  for (const auto& c : cols) basis.push_back(Eigen::Map<const Eigen::MatrixXd>(c.data(), d, d));
  return basis;
}

std::shared_ptr<const IrrepSet> compute_irreps(const GroupPtr& gp) {
  const Group& G = *gp;
  const int n = G.order();
  Representation reg = regular(gp);
  std::vector<Eigen::MatrixXd> R(n);
  for (int g = 0; g < n; ++g) R[g] = reg.matrix(g);
  for (int attempt = 0; attempt < 20; ++attempt) {
    std::mt19937_64 rng(0x5eed1234u + attempt);
    std::normal_distribution<double> nd;
    Eigen::MatrixXd M(n, n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j <= i; ++j) M(i, j) = M(j, i) = nd(rng);
    Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
    for (int g = 0; g < n; ++g) A += R[g] * M * R[g].transpose();
    A /= n;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(A);
    const Eigen::VectorXd& lam = es.eigenvalues();
    const double scale = std::max(1.0, lam.cwiseAbs().maxCoeff());
    // Cluster equal eigenvalues (they are exactly degenerate for one irreducible copy).
    std::vector<std::pair<int, int>> clusters;
    for (int i = 0; i < n;) {
      int j = i + 1;
      while (j < n && lam[j] - lam[j - 1] < 1e-7 * scale) ++j;
      clusters.emplace_back(i, j - i);
      i = j;
    }
    bool ok = true;
    std::vector<Irrep> found;
    std::vector<Eigen::VectorXd> chars;
    for (auto [start, len] : clusters) {
      Eigen::MatrixXd Q = es.eigenvectors().middleCols(start, len);
      Eigen::VectorXd chi(n);
      for (int g = 0; g < n; ++g) chi[g] = (Q.transpose() * R[g] * Q).trace();
      auto [e, fs] = character_invariants(G, chi);
      IrrepType type;
      if (!is_irreducible_signature(e, fs, &type)) {
        ok = false;  // an accidental degeneracy: try another random commutant element
        break;
      }
      bool dup = false;
      for (const auto& c : chars) dup |= (c - chi).cwiseAbs().maxCoeff() < 1e-6;
      if (dup) continue;
      chars.push_back(chi);
      Irrep ir;
      ir.rep = restrict_to(reg, Q, "irrep");
      if (Q.cols() == 1) {
        // One-dimensional irreps are exactly +-1 on each generator: store them as such.
        std::vector<int> signs;
        for (int s : G.generators()) signs.push_back(ir.rep.matrix(s)(0, 0) > 0 ? 1 : -1);
        ir.rep = one_dimensional(gp, signs, "irrep");
      }
      ir.type = type;
      ir.endo_dim = static_cast<int>(type);
      found.push_back(std::move(ir));
    }
    if (!ok) continue;
    // Completeness: sum over classes of d^2 / e equals |G|.
    int total = 0;
    for (const auto& ir : found) total += ir.dim() * ir.dim() / ir.endo_dim;
    if (total != n) continue;
    // Deterministic order: trivial first, then by dimension, then by character.
    std::vector<int> idx(found.size());
    for (size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<int>(i);
    auto is_trivial = [&](int i) {
      return found[i].dim() == 1 && (found[i].rep.character().array() > 0.5).all();
    };
    std::sort(idx.begin(), idx.end(), [&](int a, int b) {
      if (is_trivial(a) != is_trivial(b)) return is_trivial(a);
      if (found[a].dim() != found[b].dim()) return found[a].dim() < found[b].dim();
      const auto &ca = found[a].rep.character(), &cb = found[b].rep.character();
      for (int g = 0; g < n; ++g)
        if (std::abs(ca[g] - cb[g]) > 1e-6) return ca[g] > cb[g];
      return false;
    });
    auto set = std::make_shared<IrrepSet>();
    for (size_t k = 0; k < idx.size(); ++k) {
      Irrep ir = std::move(found[idx[k]]);
      ir.rep = ir.rep.renamed("irrep" + std::to_string(k));
      ir.endo_basis = endomorphism_basis(ir.rep);
      if (static_cast<int>(ir.endo_basis.size()) != ir.endo_dim)
        throw std::runtime_error("irreps of " + G.name() + ": irrep " + std::to_string(k) +
                                 " has an endomorphism algebra of dimension " +
                                 std::to_string(ir.endo_basis.size()) + ", characters say " +
                                 std::to_string(ir.endo_dim));
      set->irreps.push_back(std::move(ir));
    }
    return set;
  }
  throw std::runtime_error("irreps of " + G.name() +
                           ": the regular representation did not split into irreducible "
                           "eigenspaces after 20 random commutant elements");
}

}  // namespace

const char* to_string(IrrepType t) {
  switch (t) {
    case IrrepType::kReal:
      return "real";
    case IrrepType::kComplex:
      return "complex";
    case IrrepType::kQuaternionic:
      return "quaternionic";
  }
  return "?";
}

const IrrepSet& Group::irreps() const {
  std::call_once(irreps_once_, [this] {
    // The regular representation needs a GroupPtr; alias this group without owning it (the
    // representations built here live inside the group and never outlive it).
    GroupPtr self(std::shared_ptr<const Group>(), this);
    irreps_ = compute_irreps(self);
  });
  return *irreps_;
}

const std::vector<Irrep>& irreps(const GroupPtr& g) { return g->irreps().irreps; }

std::vector<int> irrep_multiplicities(const Representation& rho) {
  const Group& G = *rho.group();
  std::vector<int> m;
  for (const auto& ir : irreps(rho.group())) {
    double v = rho.character().dot(ir.rep.character()) / G.order() / ir.endo_dim;
    int k = static_cast<int>(std::lround(v));
    if (std::abs(v - k) > 1e-6)
      throw std::runtime_error("irrep_multiplicities of '" + rho.name() + "': multiplicity of " +
                               ir.rep.name() + " is " + std::to_string(v) +
                               ", not an integer (the representation is not orthogonal?)");
    m.push_back(k);
  }
  return m;
}

const IsotypicDecomposition& isotypic_decomposition(const Representation& rho) {
  static std::mutex mu;
  static std::map<uint64_t, std::shared_ptr<IsotypicDecomposition>> cache;
  {
    std::lock_guard<std::mutex> lock(mu);
    auto it = cache.find(rho.id());
    if (it != cache.end()) return *it->second;
  }
  const Group& G = *rho.group();
  const auto& irs = irreps(rho.group());
  auto dec = std::make_shared<IsotypicDecomposition>();
  dec->multiplicity = irrep_multiplicities(rho);
  const int n = rho.dim();
  dec->Q = Eigen::MatrixXd::Zero(n, n);
  int col = 0;
  std::mt19937_64 rng(0x150f1c);
  std::normal_distribution<double> nd;
  for (size_t i = 0; i < irs.size(); ++i) {
    dec->offset.push_back(col);
    const Irrep& ir = irs[i];
    const int d = ir.dim();
    const int start = col;
    for (int k = 0; k < dec->multiplicity[i]; ++k) {
      bool done = false;
      for (int attempt = 0; attempt < 10 && !done; ++attempt) {
        // T = (1/|G|) sum_g rho(g) X D(g)^T intertwines D -> rho; deflating by the copies found
        // so far keeps it an intertwiner (their span is invariant) with an orthogonal image.
        Eigen::MatrixXd X(n, d);
        for (Eigen::Index t = 0; t < X.size(); ++t) X.data()[t] = nd(rng);
        Eigen::MatrixXd T = Eigen::MatrixXd::Zero(n, d);
        for (int g = 0; g < G.order(); ++g) T += rho.apply(g, X) * ir.rep.matrix(g).transpose();
        T /= G.order();
        if (col > start) {
          auto U = dec->Q.middleCols(start, col - start);
          T -= U * (U.transpose() * T);
          T -= U * (U.transpose() * T);
        }
        // T^T T is a symmetric element of End_G(D), hence c I.
        Eigen::MatrixXd TT = T.transpose() * T;
        double c = TT.trace() / d;
        if (c < 1e-6) continue;
        if ((TT - c * Eigen::MatrixXd::Identity(d, d)).cwiseAbs().maxCoeff() > 1e-8 * c)
          throw std::runtime_error("isotypic_decomposition of '" + rho.name() +
                                   "': intertwiner for " + ir.rep.name() +
                                   " is not a scaled isometry");
        dec->Q.middleCols(col, d) = T / std::sqrt(c);
        col += d;
        done = true;
      }
      if (!done)
        throw std::runtime_error("isotypic_decomposition of '" + rho.name() +
                                 "': could not find copy " + std::to_string(k) + " of " +
                                 ir.rep.name());
    }
  }
  if (col != n)
    throw std::runtime_error("isotypic_decomposition of '" + rho.name() + "': irreps fill " +
                             std::to_string(col) + " of " + std::to_string(n) + " dimensions");
  std::lock_guard<std::mutex> lock(mu);
  auto& slot = cache[rho.id()];
  if (!slot) slot = dec;
  return *slot;
}

}  // namespace symflow::eq
