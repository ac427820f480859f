#include "equivariance/irreps.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <numeric>
#include <stdexcept>
#include <string>

#include "common/rng.h"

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

// Pivoted block Gram-Schmidt over an ordered list of candidates: the canonical way every basis
// of this file is chosen, so that it depends on the candidates' order and values only, not on the
// choices of an eigensolver or of random draws.
//
// Candidate k is the n x d block of columns [k d, k d + d) of `cand`; its part orthogonal to the
// blocks accepted so far always satisfies R^T R = c I (d = 1 vectors, or intertwiners
// D -> rho), and c = |R|_F^2 / d is its size. Repeatedly the largest remaining candidate is
// accepted (of those within a relative 1e-9 of the largest, the first: exact ties, which signed
// permutations produce everywhere, are broken by position, never by rounding), orthogonalised
// again against the accepted blocks, normalised, and removed from every other candidate. The
// columns of `fixed` (orthonormal) are removed first and not returned. Returns `count`
// orthonormal blocks side by side (n x count d) in candidate order (not acceptance order), and
// in *rest the largest c left over. Throws, naming `who`, if fewer than `count` candidates are
// independent.
Eigen::MatrixXd pivoted_gram_schmidt(Eigen::MatrixXd cand, int d, const Eigen::MatrixXd& fixed,
                                     int count, const std::string& who, double* rest = nullptr) {
  const Eigen::Index n = cand.rows();
  Eigen::Index blocks = cand.cols() / d;
  auto size_of = [&](Eigen::Index k) { return cand.middleCols(k * d, d).squaredNorm() / d; };
  std::vector<Eigen::Index> origin(static_cast<size_t>(blocks));  // stored block -> candidate index
  double scale = 0;
  for (Eigen::Index k = 0; k < blocks; ++k) {
    origin[size_t(k)] = k;
    scale = std::max(scale, size_of(k));
  }
  if (fixed.cols() > 0) cand -= fixed * (fixed.transpose() * cand);
  const double negligible = 1e-20 * std::max(scale, 1e-300);
  const double independent = 1e-10 * scale;
  std::vector<double> c(static_cast<size_t>(blocks));  // 0: used or negligible
  for (Eigen::Index k = 0; k < blocks; ++k) {
    const double ck = size_of(k);
    c[size_t(k)] = ck > negligible ? ck : 0.0;
  }
  // Drops the dead blocks, keeping the order of the live ones.
  auto compact = [&] {
    Eigen::Index kept = 0;
    for (Eigen::Index k = 0; k < blocks; ++k) {
      if (c[size_t(k)] == 0.0) continue;
      if (k != kept) cand.middleCols(kept * d, d) = cand.middleCols(k * d, d);
      origin[size_t(kept)] = origin[size_t(k)];
      c[size_t(kept)] = c[size_t(k)];
      ++kept;
    }
    blocks = kept;
    origin.resize(size_t(kept));
    c.resize(size_t(kept));
    cand.conservativeResize(Eigen::NoChange, kept * d);
  };
  compact();
  // The rows where a block is non-zero (signed permutations give sparse candidates: removing a
  // sparse block only touches its rows, and exact zeros stay exact).
  auto support = [n](const Eigen::MatrixXd& U) {
    std::vector<Eigen::Index> rows;
    for (Eigen::Index i = 0; i < n; ++i)
      if ((U.row(i).array() != 0.0).any()) rows.push_back(i);
    return rows;
  };
  Eigen::MatrixXd Q(n, Eigen::Index(count) * d);             // accepted blocks, in acceptance order
  std::vector<std::pair<Eigen::Index, Eigen::Index>> order;  // (candidate, column block of Q)
  for (int step = 0; step < count; ++step) {
    double best = 0;
    for (double ck : c) best = std::max(best, ck);
    if (!(best > independent))
      throw std::runtime_error(who + ": found " + std::to_string(step) + " of " +
                               std::to_string(count) + " independent basis elements");
    size_t pick = 0;
    while (!(c[pick] > 0.0 && c[pick] >= best * (1.0 - 1e-9))) ++pick;
    Eigen::MatrixXd U = cand.middleCols(Eigen::Index(pick) * d, d);
    if (fixed.cols() > 0) U -= fixed * (fixed.transpose() * U);
    // Orthogonal again to the accepted blocks (removing them from every candidate leaves
    // rounding errors): A^T U over U's rows, then only the blocks it overlaps.
    std::vector<Eigen::Index> rows = support(U);
    if (step > 0) {
      const auto A = Q.leftCols(Eigen::Index(step) * d);
      Eigen::MatrixXd w = Eigen::MatrixXd::Zero(A.cols(), d);
      for (Eigen::Index i : rows) w += A.row(i).transpose() * U.row(i);
      for (Eigen::Index a = 0; a < A.cols(); ++a)
        if ((w.row(a).array() != 0.0).any()) U -= A.col(a) * w.row(a);
      rows = support(U);
    }
    U /= std::sqrt(U.squaredNorm() / d);
    Q.middleCols(Eigen::Index(step) * d, d) = U;
    order.emplace_back(origin[pick], Eigen::Index(step));
    c[pick] = 0.0;  // used
    // Remove U from every live candidate: W = U^T cand over U's rows, cand -= U W on them.
    Eigen::MatrixXd W = Eigen::MatrixXd::Zero(d, cand.cols());
    if (Eigen::Index(rows.size()) * 4 < n) {
      for (Eigen::Index i : rows) W.noalias() += U.row(i).transpose() * cand.row(i);
      for (Eigen::Index i : rows) cand.row(i).noalias() -= U.row(i) * W;
    } else {
      W.noalias() = U.transpose() * cand;
      cand.noalias() -= U * W;
    }
    int dead = 0;
    for (Eigen::Index k = 0; k < blocks; ++k) {
      if (c[size_t(k)] == 0.0) {
        ++dead;
        continue;
      }
      if (!(W.middleCols(k * d, d).array() != 0.0).any()) continue;  // untouched
      const double ck = size_of(k);
      c[size_t(k)] = ck > negligible ? ck : 0.0;
      dead += c[size_t(k)] == 0.0;
    }
    if (dead * 2 > blocks) compact();
  }
  if (rest) {
    *rest = 0;
    for (double ck : c) *rest = std::max(*rest, ck);
  }
  std::sort(order.begin(), order.end());
  Eigen::MatrixXd out(n, Eigen::Index(count) * d);
  for (size_t k = 0; k < order.size(); ++k)
    out.middleCols(Eigen::Index(k) * d, d) = Q.middleCols(order[k].second * d, d);
  return out;
}

// The canonical orthonormal basis of the column span of Q (orthonormal columns): pivoted
// Gram-Schmidt of the projections P e_j (P = Q Q^T, which does not depend on the basis Q the
// eigensolver happened to return) of the unit vectors in index order.
Eigen::MatrixXd canonical_span_basis(const Eigen::MatrixXd& Q, const std::string& who) {
  return pivoted_gram_schmidt(Q * Q.transpose(), 1, Eigen::MatrixXd(Q.rows(), 0), int(Q.cols()),
                              who);
}

// Orthonormal (Frobenius) basis of End_G(D), e elements, whose first element is I / sqrt(d): the
// group averages (1/|G|) sum_g D(g) E_rs D(g)^T of the unit matrices E_rs (column-major order),
// which span End_G(D), made orthonormal by pivoted Gram-Schmidt after I / sqrt(d). Throws if
// End_G(D) does not have dimension e.
std::vector<Eigen::MatrixXd> endomorphism_basis(const Representation& D, int e) {
  const int d = D.dim();
  const int n = D.group()->order();
  const std::string who = "irreps of " + D.group()->name() + ": End_G(" + D.name() + ")";
  Eigen::MatrixXd cand = Eigen::MatrixXd::Zero(d * d, d * d);
  for (int g = 0; g < n; ++g) {
    const Eigen::MatrixXd Dg = D.matrix(g);
    for (int s = 0; s < d; ++s)
      for (int r = 0; r < d; ++r) {
        // D(g) E_rs D(g)^T = D(g)[:, r] D(g)[:, s]^T, vectorised column-major.
        const Eigen::MatrixXd A = Dg.col(r) * Dg.col(s).transpose() / double(n);
        cand.col(s * d + r) += Eigen::Map<const Eigen::VectorXd>(A.data(), d * d);
      }
  }
  const Eigen::MatrixXd eye = Eigen::MatrixXd::Identity(d, d) / std::sqrt(double(d));
  const Eigen::MatrixXd id = Eigen::Map<const Eigen::VectorXd>(eye.data(), d * d);
  double rest = 0;
  const Eigen::MatrixXd cols = pivoted_gram_schmidt(std::move(cand), 1, id, e - 1, who, &rest);
  if (rest > 1e-10)
    throw std::runtime_error(who + " has dimension above " + std::to_string(e) +
                             ", the characters say " + std::to_string(e));
  std::vector<Eigen::MatrixXd> basis{eye};
  for (Eigen::Index k = 0; k < cols.cols(); ++k)
    basis.push_back(Eigen::Map<const Eigen::MatrixXd>(cols.col(k).data(), d, d));
  return basis;
}

std::shared_ptr<const IrrepSet> compute_irreps(const GroupPtr& gp) {
  const Group& G = *gp;
  const int n = G.order();
  Representation reg = regular(gp);
  std::vector<Eigen::MatrixXd> R(n);
  for (int g = 0; g < n; ++g) R[g] = reg.matrix(g);
  for (int attempt = 0; attempt < 20; ++attempt) {
    // A generic symmetric M from the portable generator: the same draws on every platform.
    Rng rng(0x5eed1234u + attempt);
    Eigen::MatrixXd M(n, n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j <= i; ++j) M(i, j) = M(j, i) = standard_normal(rng);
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
      // The eigenspace's canonical basis, not the eigensolver's (any rotation of it, and of any
      // sign): the irrep's matrices D(g) = Q^T R(g) Q depend on that basis.
      Eigen::MatrixXd Q =
          canonical_span_basis(es.eigenvectors().middleCols(start, len), "irreps of " + G.name());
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
      ir.endo_basis = endomorphism_basis(ir.rep, ir.endo_dim);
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
  for (size_t i = 0; i < irs.size(); ++i) {
    dec->offset.push_back(col);
    const Irrep& ir = irs[i];
    const int d = ir.dim();
    const int m = dec->multiplicity[i];
    if (m == 0) continue;
    // Candidates, in a fixed order: the intertwiners D -> rho that the group average
    // T = (1/|G|) sum_g rho(g) X D(g)^T makes of X = e_j e_r^T (j = 0..n-1, r = 0..d-1), i.e.
    // T[:, s] = (1/|G|) sum_g rho(g)[:, j] D(g)[s, r]. They span every copy of D in rho; pivoted
    // Gram-Schmidt picks m orthogonal copies without random draws or eigensolvers, so the copies
    // (their signs included) are fixed by rho alone.
    // Candidate k = j d + r is columns [k d, k d + d) of cand.
    Eigen::MatrixXd cand = Eigen::MatrixXd::Zero(n, Eigen::Index(n) * d * d);
    for (int g = 0; g < G.order(); ++g) {
      const Eigen::MatrixXd Rg = rho.matrix(g);
      const Eigen::MatrixXd Dg = ir.rep.matrix(g) / double(G.order());
      for (int j = 0; j < n; ++j)
        for (int r = 0; r < d; ++r)
          for (int s = 0; s < d; ++s)
            if (Dg(s, r) != 0.0)
              cand.col((Eigen::Index(j) * d + r) * d + s) += Dg(s, r) * Rg.col(j);
    }
    const Eigen::MatrixXd copies =
        pivoted_gram_schmidt(std::move(cand), d, Eigen::MatrixXd(n, 0), m,
                             "isotypic_decomposition of '" + rho.name() + "', " + ir.rep.name());
    for (int k = 0; k < m; ++k) {
      const auto U = copies.middleCols(Eigen::Index(k) * d, d);
      // U^T U = I for an isometric intertwiner (the copies are orthonormal blocks).
      if ((U.transpose() * U - Eigen::MatrixXd::Identity(d, d)).cwiseAbs().maxCoeff() > 1e-8)
        throw std::runtime_error("isotypic_decomposition of '" + rho.name() +
                                 "': intertwiner for " + ir.rep.name() +
                                 " is not a scaled isometry");
      dec->Q.middleCols(col, d) = U;
      col += d;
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
