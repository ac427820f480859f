#include "equivariance/commutant.h"

#include <chrono>
#include <cmath>
#include <map>
#include <mutex>
#include <stdexcept>
#include <suitesparse/SuiteSparseQR.hpp>
#include <tuple>

#include "equivariance/irreps.h"

namespace symflow::eq {
namespace {

using Clock = std::chrono::steady_clock;
using Triplet = Eigen::Triplet<double>;

void check_pair(const Representation& in, const Representation& out, const char* what) {
  if (!in.valid() || !out.valid())
    throw std::invalid_argument(std::string(what) + ": empty representation");
  if (in.group() != out.group())
    throw std::invalid_argument(std::string(what) + ": '" + in.name() + "' belongs to " +
                                in.group()->name() + ", '" + out.name() + "' to " +
                                out.group()->name());
}

// Appends the non-zeros of a dense or signed-permutation generator image: fn(row, col, value).
template <class Fn>
void for_each_entry(const Representation& r, int g, Fn fn) {
  if (r.is_signed_perm()) {
    const SignedPerm& p = r.signed_perm(g);
    for (int i = 0; i < r.dim(); ++i) fn(i, p.perm[i], double(p.sign[i]));
  } else {
    Eigen::MatrixXd M = r.matrix(g);
    for (int c = 0; c < M.cols(); ++c)
      for (int i = 0; i < M.rows(); ++i)
        if (M(i, c) != 0.0) fn(i, c, M(i, c));
  }
}

Eigen::SparseMatrix<double> dense_to_sparse_columns(const Eigen::MatrixXd& B) {
  Eigen::SparseMatrix<double> S = B.sparseView(1.0, 1e-14);
  S.makeCompressed();
  return S;
}

// ---- kSparse: SuiteSparseQR of K^T -------------------------------------------------------
Eigen::SparseMatrix<double> sparse_nullspace(const Representation& in, const Representation& out) {
  Eigen::SparseMatrix<double> K = commutant_constraint(in, out);  // m x N
  const int64_t N = K.cols(), m = K.rows();
  cholmod_common cc;
  cholmod_l_start(&cc);
  // K^T as a cholmod_sparse (N x m, column-compressed): column r of K^T is row r of K.
  Eigen::SparseMatrix<double> KT = K.transpose();
  KT.makeCompressed();
  cholmod_sparse* At = cholmod_l_allocate_sparse(N, m, KT.nonZeros(), 1, 1, 0, CHOLMOD_REAL, &cc);
  auto* Ap = static_cast<SuiteSparse_long*>(At->p);
  auto* Ai = static_cast<SuiteSparse_long*>(At->i);
  auto* Ax = static_cast<double*>(At->x);
  for (int64_t c = 0; c <= m; ++c) Ap[c] = KT.outerIndexPtr()[c];
  for (int64_t k = 0; k < KT.nonZeros(); ++k) {
    Ai[k] = KT.innerIndexPtr()[k];
    Ax[k] = KT.valuePtr()[k];
  }
  cholmod_sparse* Q = nullptr;
  cholmod_sparse* R = nullptr;
  SuiteSparse_long* E = nullptr;
  // Full Q (econ = N): its trailing N - rank columns are orthogonal to range(K^T) = null(K)^perp.
  SuiteSparse_long rank =
      SuiteSparseQR<double>(SPQR_ORDERING_DEFAULT, SPQR_DEFAULT_TOL, N, At, &Q, &R, &E, &cc);
  if (rank < 0 || Q == nullptr) {
    cholmod_l_free_sparse(&At, &cc);
    cholmod_l_finish(&cc);
    throw std::runtime_error("commutant (sparse) of '" + in.name() + "' -> '" + out.name() +
                             "': SuiteSparseQR failed (status " + std::to_string(cc.status) + ")");
  }
  std::vector<Triplet> trips;
  auto* Qp = static_cast<SuiteSparse_long*>(Q->p);
  auto* Qi = static_cast<SuiteSparse_long*>(Q->i);
  auto* Qx = static_cast<double*>(Q->x);
  for (SuiteSparse_long c = rank; c < static_cast<SuiteSparse_long>(Q->ncol); ++c)
    for (SuiteSparse_long k = Qp[c]; k < Qp[c + 1]; ++k)
      if (std::abs(Qx[k]) > 1e-15) trips.emplace_back(Qi[k], c - rank, Qx[k]);
  Eigen::SparseMatrix<double> B(N, static_cast<Eigen::Index>(Q->ncol) - rank);
  B.setFromTriplets(trips.begin(), trips.end());
  B.makeCompressed();
  cholmod_l_free_sparse(&Q, &cc);
  cholmod_l_free_sparse(&R, &cc);
  if (E) cholmod_l_free(N, sizeof(SuiteSparse_long), E, &cc);
  cholmod_l_free_sparse(&At, &cc);
  cholmod_l_finish(&cc);
  return B;
}

// ---- kStructured, signed permutations: the +-1 orbit basis --------------------------------
Eigen::SparseMatrix<double> orbit_basis(const Representation& in, const Representation& out) {
  const Group& G = *in.group();
  const int ni = in.dim(), no = out.dim();
  const int64_t N = int64_t(ni) * no;
  std::vector<int32_t> orbit(N, -1);
  std::vector<int8_t> sgn(N, 0);
  std::vector<const SignedPerm*> pin, pout;
  for (int s : G.generators()) {
    pin.push_back(&in.signed_perm(s));
    pout.push_back(&out.signed_perm(s));
  }
  std::vector<Triplet> trips;
  std::vector<int64_t> members;
  int cols = 0, orbit_count = 0;
  // W is invariant iff W[i, j] = s_out[i] s_in[j] W[p_out[i], p_in[j]] for every generator:
  // walk each orbit of index pairs, propagate the sign, and drop orbits whose sign conflicts.
  for (int64_t start = 0; start < N; ++start) {
    if (orbit[start] >= 0) continue;
    const int oid = orbit_count++;
    members.clear();
    members.push_back(start);
    orbit[start] = oid;
    sgn[start] = 1;
    bool consistent = true;
    for (size_t h = 0; h < members.size(); ++h) {
      const int64_t idx = members[h];
      const int j = static_cast<int>(idx / no), i = static_cast<int>(idx % no);  // column-major
      for (size_t k = 0; k < pin.size(); ++k) {
        const int i2 = pout[k]->perm[i], j2 = pin[k]->perm[j];
        const int8_t s2 = static_cast<int8_t>(sgn[idx] * pout[k]->sign[i] * pin[k]->sign[j]);
        const int64_t idx2 = int64_t(j2) * no + i2;
        if (orbit[idx2] < 0) {
          orbit[idx2] = oid;
          sgn[idx2] = s2;
          members.push_back(idx2);
        } else if (sgn[idx2] != s2) {
          consistent = false;
        }
      }
    }
    if (!consistent) continue;
    const double v = 1.0 / std::sqrt(double(members.size()));
    for (int64_t idx : members) trips.emplace_back(idx, cols, v * sgn[idx]);
    ++cols;
  }
  Eigen::SparseMatrix<double> B(N, cols);
  B.setFromTriplets(trips.begin(), trips.end());
  B.makeCompressed();
  return B;
}

// ---- kStructured, general: the isotypic basis ------------------------------------------------
Eigen::SparseMatrix<double> isotypic_basis(const Representation& in, const Representation& out) {
  const auto& irs = irreps(in.group());
  const IsotypicDecomposition& di = isotypic_decomposition(in);
  const IsotypicDecomposition& dout = isotypic_decomposition(out);
  const int ni = in.dim(), no = out.dim();
  std::vector<Triplet> trips;
  int cols = 0;
  for (size_t r = 0; r < irs.size(); ++r) {
    const int d = irs[r].dim();
    for (int c = 0; c < di.multiplicity[r]; ++c)
      for (int a = 0; a < dout.multiplicity[r]; ++a)
        for (const Eigen::MatrixXd& F : irs[r].endo_basis) {
          // B = Q_out[:, copy a] F Q_in[:, copy c]^T; unit Frobenius norm since the copies are
          // isometric embeddings and F has unit norm.
          Eigen::MatrixXd B = dout.Q.middleCols(dout.offset[r] + a * d, d) * F *
                              di.Q.middleCols(di.offset[r] + c * d, d).transpose();
          for (int jj = 0; jj < ni; ++jj)
            for (int ii = 0; ii < no; ++ii)
              if (std::abs(B(ii, jj)) > 1e-15)
                trips.emplace_back(int64_t(jj) * no + ii, cols, B(ii, jj));
          ++cols;
        }
  }
  Eigen::SparseMatrix<double> S(int64_t(ni) * no, cols);
  S.setFromTriplets(trips.begin(), trips.end());
  S.makeCompressed();
  return S;
}

}  // namespace

const char* to_string(CommutantMethod m) {
  switch (m) {
    case CommutantMethod::kAuto:
      return "auto";
    case CommutantMethod::kDense:
      return "dense";
    case CommutantMethod::kSparse:
      return "sparse";
    case CommutantMethod::kStructured:
      return "structured";
  }
  return "?";
}

CommutantMethod commutant_method_from_string(const std::string& s) {
  if (s == "auto") return CommutantMethod::kAuto;
  if (s == "dense") return CommutantMethod::kDense;
  if (s == "sparse") return CommutantMethod::kSparse;
  if (s == "structured") return CommutantMethod::kStructured;
  throw std::invalid_argument("commutant method '" + s +
                              "': expected auto, dense, sparse or structured");
}

Eigen::MatrixXd CommutantBasis::element(int j) const {
  Eigen::VectorXd v = basis.col(j);
  return Eigen::Map<const Eigen::MatrixXd>(v.data(), dim_out, dim_in);
}

Eigen::MatrixXd CommutantBasis::combine(const Eigen::VectorXd& c) const {
  if (c.size() != size())
    throw std::invalid_argument("CommutantBasis::combine: " + std::to_string(c.size()) +
                                " coefficients for a basis of " + std::to_string(size()));
  Eigen::VectorXd v = basis * c;
  return Eigen::Map<const Eigen::MatrixXd>(v.data(), dim_out, dim_in);
}

Eigen::VectorXd CommutantBasis::project(const Eigen::MatrixXd& W) const {
  if (W.rows() != dim_out || W.cols() != dim_in)
    throw std::invalid_argument("CommutantBasis::project: W is " + std::to_string(W.rows()) + "x" +
                                std::to_string(W.cols()) + ", expected " + std::to_string(dim_out) +
                                "x" + std::to_string(dim_in));
  Eigen::Map<const Eigen::VectorXd> w(W.data(), W.size());
  return basis.transpose() * w;
}

Eigen::SparseMatrix<double> commutant_constraint(const Representation& in,
                                                 const Representation& out) {
  check_pair(in, out, "commutant_constraint");
  const Group& G = *in.group();
  const int ni = in.dim(), no = out.dim();
  const int64_t N = int64_t(ni) * no;
  std::vector<Triplet> trips;
  for (int k = 0; k < G.num_generators(); ++k) {
    const int s = G.generator(k);
    const int64_t row0 = k * N;
    // Row (r, c): (rho_out W)[r, c] - (W rho_in)[r, c].
    for_each_entry(out, s, [&](int r, int kk, double v) {
      for (int c = 0; c < ni; ++c)
        trips.emplace_back(row0 + int64_t(c) * no + r, int64_t(c) * no + kk, v);
    });
    for_each_entry(in, s, [&](int kk, int c, double v) {
      for (int r = 0; r < no; ++r)
        trips.emplace_back(row0 + int64_t(c) * no + r, int64_t(kk) * no + r, -v);
    });
  }
  Eigen::SparseMatrix<double> K(G.num_generators() * N, N);
  K.setFromTriplets(trips.begin(), trips.end());  // sums duplicates (diagonal terms)
  K.prune(0.0);
  K.makeCompressed();
  return K;
}

Eigen::MatrixXd dense_commutant_nullspace(const Representation& in, const Representation& out) {
  Eigen::SparseMatrix<double> K = commutant_constraint(in, out);
  Eigen::MatrixXd KtK = Eigen::MatrixXd(K.transpose() * K);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(KtK);
  const Eigen::VectorXd& lam = es.eigenvalues();  // ascending, >= 0
  const double tol = 1e-8 * std::max(1.0, lam.cwiseAbs().maxCoeff());
  int k = 0;
  while (k < lam.size() && lam[k] < tol) ++k;
  return es.eigenvectors().leftCols(k);
}

int commutant_dimension(const Representation& in, const Representation& out) {
  check_pair(in, out, "commutant_dimension");
  return static_cast<int>(std::lround(Representation::character_inner(in, out)));
}

CommutantBasis solve_commutant(const Representation& in, const Representation& out,
                               CommutantMethod method) {
  check_pair(in, out, "commutant_basis");
  auto t0 = Clock::now();
  CommutantBasis b;
  b.dim_in = in.dim();
  b.dim_out = out.dim();
  if (method == CommutantMethod::kAuto) method = CommutantMethod::kStructured;
  b.method = method;
  switch (method) {
    case CommutantMethod::kDense:
      b.basis = dense_to_sparse_columns(dense_commutant_nullspace(in, out));
      break;
    case CommutantMethod::kSparse:
      b.basis = sparse_nullspace(in, out);
      break;
    default:
      b.basis = (in.is_signed_perm() && out.is_signed_perm()) ? orbit_basis(in, out)
                                                              : isotypic_basis(in, out);
      break;
  }
  b.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  const int expect = commutant_dimension(in, out);
  if (b.size() != expect)
    throw std::runtime_error("commutant_basis('" + in.name() + "' -> '" + out.name() + "', " +
                             to_string(method) + "): found " + std::to_string(b.size()) +
                             " basis elements, the character formula says " +
                             std::to_string(expect));
  return b;
}

std::shared_ptr<const CommutantBasis> commutant_basis(const Representation& in,
                                                      const Representation& out,
                                                      CommutantMethod method) {
  static std::mutex mu;
  static std::map<std::tuple<uint64_t, uint64_t, int>, std::shared_ptr<const CommutantBasis>> cache;
  auto key = std::make_tuple(in.id(), out.id(), static_cast<int>(method));
  {
    std::lock_guard<std::mutex> lock(mu);
    auto it = cache.find(key);
    if (it != cache.end()) return it->second;
  }
  auto b = std::make_shared<const CommutantBasis>(solve_commutant(in, out, method));
  std::lock_guard<std::mutex> lock(mu);
  auto& slot = cache[key];
  if (!slot) slot = b;
  return slot;
}

double max_constraint_residual(const Representation& in, const Representation& out,
                               const CommutantBasis& b) {
  Eigen::SparseMatrix<double> K = commutant_constraint(in, out);
  Eigen::SparseMatrix<double> KB = K * b.basis;
  double m = 0;
  for (int k = 0; k < KB.outerSize(); ++k)
    for (Eigen::SparseMatrix<double>::InnerIterator it(KB, k); it; ++it)
      m = std::max(m, std::abs(it.value()));
  return m;
}

Eigen::MatrixXd group_average(const Representation& in, const Representation& out,
                              const Eigen::MatrixXd& W) {
  check_pair(in, out, "group_average");
  const Group& G = *in.group();
  Eigen::MatrixXd acc = Eigen::MatrixXd::Zero(W.rows(), W.cols());
  for (int g = 0; g < G.order(); ++g) {
    Eigen::MatrixXd RW = out.apply(g, W);            // rho_out(g) W
    acc += in.apply(g, RW.transpose()).transpose();  // (rho_in(g) (rho_out W)^T)^T
  }
  return acc / G.order();
}

double max_principal_angle(const Eigen::MatrixXd& U, const Eigen::MatrixXd& V) {
  if (U.cols() != V.cols() || U.rows() != V.rows()) return M_PI / 2;
  if (U.cols() == 0) return 0;
  // sin of the largest angle = || (I - U U^T) V ||_2 (accurate for tiny angles, unlike acos).
  Eigen::MatrixXd P = V - U * (U.transpose() * V);
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(P);
  double s = svd.singularValues().size() ? svd.singularValues()[0] : 0.0;
  return std::asin(std::min(1.0, s));
}

}  // namespace symflow::eq
