// The equivariant bases are canonical and fingerprinted: fixed (golden) fingerprints of the bases
// the flow-matching models use, exact structure where it is known in closed form, and
// checkpoints that refuse a basis other than the one they were written with.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <string>

#include "equivariance/basis_fingerprint.h"
#include "equivariance/fourier.h"
#include "equivariance/irreps.h"
#include "equivariance/layers.h"
#include "nn/checkpoint.h"
#include "nn/layers.h"
#include "nn/safetensors.h"
#include "tests/support/scratch.h"

namespace symflow::eq {
namespace {

// One C2 for the whole file (representations of different group objects do not mix).
const GroupPtr& C2() {
  static const GroupPtr g = c2();
  return g;
}

// A task-like reflection of C2 on 7 coordinates: two swapped pairs (one with a sign flip), a
// negated coordinate, two fixed ones.
SignedPerm task_reflection() {
  SignedPerm p;
  p.perm = {1, 0, 3, 2, 4, 5, 6};
  p.sign = {1, 1, -1, -1, -1, 1, 1};
  return p;
}

Representation task_rep() { return signed_permutation(C2(), {task_reflection()}, "task"); }

// The golden fingerprints (computed by this construction; the rounding to 1e-6 makes them the
// same with or without AVX-512/FMA, checked). A change here means every checkpoint with
// equivariant layers written before it is refused at load (its coefficients would compute another
// function): change the basis construction only deliberately, and these values with it.
constexpr const char* kRegular1 = "daebd2b8c28f3e84";
constexpr const char* kRegular64 = "a243cf1f8b8fc951";
constexpr const char* kTask = "fd61b189b91a649e";
constexpr const char* kTaskPlusTime = "575d09802b6dd2fa";
constexpr const char* kD4Regular = "feb7d41c43f2f655";
constexpr const char* kELinear = "2fc5ce95571740bc";

TEST(BasisFingerprint, GoldenFingerprintsOfC2Bases) {
  EXPECT_EQ(FourierBasis::of(regular(C2()))->fingerprint(), kRegular1);
  EXPECT_EQ(FourierBasis::of(multiple(regular(C2()), 64))->fingerprint(), kRegular64);
  EXPECT_EQ(FourierBasis::of(task_rep())->fingerprint(), kTask);
  EXPECT_EQ(FourierBasis::of(direct_sum(task_rep(), trivial(C2(), 3)))->fingerprint(),
            kTaskPlusTime);
  nn::Rng rng(0);
  ELinear<float> lin(direct_sum(task_rep(), trivial(C2(), 3)), multiple(regular(C2()), 4), rng);
  EXPECT_EQ(lin.basis_fingerprint(), kELinear);
}

TEST(BasisFingerprint, GoldenFingerprintOfANonAbelianGroup) {
  // D4 has a 2-dimensional irrep, found as an eigenspace of a random commutant element (portable
  // draws) and given its canonical basis, so this pins the eigensolver path too.
  EXPECT_EQ(FourierBasis::of(regular(dihedral(4)))->fingerprint(), kD4Regular);
}

TEST(BasisFingerprint, SameRepresentationSameFingerprintDifferentOtherwise) {
  // Built twice (two ids, two cache entries): the same basis.
  EXPECT_EQ(FourierBasis::of(task_rep())->fingerprint(),
            FourierBasis::of(task_rep())->fingerprint());
  SignedPerm q = task_reflection();
  q.sign[4] = 1;  // one sign of the representation changed: another basis
  EXPECT_NE(FourierBasis::of(signed_permutation(C2(), {q}, "other"))->fingerprint(),
            FourierBasis::of(task_rep())->fingerprint());
  EXPECT_NE(FourierBasis::of(multiple(regular(C2()), 63))->fingerprint(),
            FourierBasis::of(multiple(regular(C2()), 64))->fingerprint());
}

TEST(CanonicalBasis, C2RegularIsTheHadamardMatrix) {
  // Columns (1, 1)/sqrt 2 (trivial) and (1, -1)/sqrt 2 (sign), signs fixed, not the solver's.
  const IsotypicDecomposition& d = isotypic_decomposition(regular(C2()));
  const double h = 1.0 / std::sqrt(2.0);
  Eigen::MatrixXd H(2, 2);
  H << h, h, h, -h;
  EXPECT_LT((d.Q - H).cwiseAbs().maxCoeff(), 1e-15) << d.Q;
}

TEST(CanonicalBasis, SignedPermutationCopiesAreSparseAndInIndexOrder) {
  const IsotypicDecomposition& d = isotypic_decomposition(task_rep());
  ASSERT_EQ(d.multiplicity, (std::vector<int>{4, 3}));
  const double h = 1.0 / std::sqrt(2.0);
  Eigen::MatrixXd expect = Eigen::MatrixXd::Zero(7, 7);
  // Trivial: e0 + e1, e2 - e3, e5, e6; sign: e0 - e1, e2 + e3, e4.
  expect(0, 0) = h, expect(1, 0) = h;
  expect(2, 1) = h, expect(3, 1) = -h;
  expect(5, 2) = 1;
  expect(6, 3) = 1;
  expect(0, 4) = h, expect(1, 4) = -h;
  expect(2, 5) = h, expect(3, 5) = h;
  expect(4, 6) = 1;
  EXPECT_LT((d.Q - expect).cwiseAbs().maxCoeff(), 1e-15) << d.Q;
}

TEST(CanonicalBasis, EndomorphismBasesAreOrthonormalAndStartWithTheIdentity) {
  // Q8 has a quaternionic irrep (End = H, 4 elements), C3 a complex one (End = C, 2 elements).
  Eigen::MatrixXd I(4, 4), J(4, 4);
  I << 0, -1, 0, 0, 1, 0, 0, 0, 0, 0, 0, -1, 0, 0, 1, 0;
  J << 0, 0, -1, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, -1, 0, 0;
  for (const GroupPtr& G : {Group::from_matrices("Q8", {I, J}), cyclic(3), dihedral(4)}) {
    for (const Irrep& ir : irreps(G)) {
      const int d = ir.dim();
      ASSERT_EQ(int(ir.endo_basis.size()), ir.endo_dim) << G->name();
      EXPECT_LT((ir.endo_basis[0] - Eigen::MatrixXd::Identity(d, d) / std::sqrt(d)).norm(), 1e-15);
      for (int a = 0; a < ir.endo_dim; ++a) {
        for (int b = 0; b < ir.endo_dim; ++b)
          EXPECT_NEAR((ir.endo_basis[a].array() * ir.endo_basis[b].array()).sum(), a == b, 1e-12)
              << G->name();
        for (int g = 0; g < G->order(); ++g)  // commutes with D(g)
          EXPECT_LT((ir.rep.matrix(g) * ir.endo_basis[a] - ir.endo_basis[a] * ir.rep.matrix(g))
                        .cwiseAbs()
                        .maxCoeff(),
                    1e-12)
              << G->name();
      }
    }
  }
}

// ---- checkpoints ----------------------------------------------------------------------------

// A checkpoint name in this process's own scratch folder (unique per run), not yet existing.
std::string scratch(const std::string& name) {
  const std::string p = symflow::test::scratch_path(name + ".safetensors");
  std::filesystem::remove(p);
  return p;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

// A small equivariant network: EMLP from the task representation + 2 invariant features.
struct Net {
  nn::Rng rng{5};
  EMLP<float> mlp{direct_sum(task_rep(), trivial(C2(), 2)), task_rep(), rng,
                  EMLPOptions{.hidden_copies = 4, .layers = 3}};
  nn::ParamList<float> params = mlp.parameters();
};

TEST(BasisCheckpoint, FingerprintsArePerLayerAndRoundTrip) {
  Net net;
  const auto layers = basis_fingerprints<float>(net.mlp);
  ASSERT_EQ(layers.size(), 3u);
  EXPECT_EQ(layers[0].first, "layers.0");
  EXPECT_EQ(layers[2].first, "layers.2");
  EXPECT_EQ(layers[1].second.size(), 16u);
  nn::Metadata meta{{"step", "1"}};
  add_basis_fingerprints<float>(net.mlp, meta);
  EXPECT_EQ(meta.at("basis.layers"), "3");
  EXPECT_EQ(meta.at("basis.layers.1"), layers[1].second);
  const std::string path = scratch("roundtrip");
  nn::save_checkpoint<float>(path, net.params, nullptr, nullptr, meta);
  Net other;  // the same architecture: the same bases
  nn::Metadata got = nn::load_checkpoint<float>(path, other.params, nullptr, nullptr);
  EXPECT_NO_THROW(check_basis_fingerprints<float>(other.mlp, got, path));
  std::filesystem::remove(path);
}

TEST(BasisCheckpoint, AnOldBasisCheckpointIsRefusedNamingTheLayer) {
  Net net;
  nn::Metadata meta;
  add_basis_fingerprints<float>(net.mlp, meta);
  const std::string path = scratch("tampered");
  nn::save_checkpoint<float>(path, net.params, nullptr, nullptr, meta);
  {
    // What a checkpoint trained in another basis looks like: same tensors, another fingerprint.
    nn::SafeTensors st = nn::SafeTensors::load(path);
    st.metadata()["basis.layers.1"] = "0123456789abcdef";
    st.save(path);
  }
  Net other;
  nn::Metadata got = nn::load_checkpoint<float>(path, other.params, nullptr, nullptr);
  const std::string e = error_of([&] { check_basis_fingerprints<float>(other.mlp, got, path); });
  EXPECT_NE(e.find(path), std::string::npos) << e;
  EXPECT_NE(e.find("'layers.1'"), std::string::npos) << e;
  EXPECT_NE(e.find("0123456789abcdef"), std::string::npos) << e;
  EXPECT_NE(e.find("retrain"), std::string::npos) << e;
  std::filesystem::remove(path);
}

TEST(BasisCheckpoint, ACheckpointWithoutFingerprintsIsRefusedForEquivariantModels) {
  Net net;
  const std::string path = scratch("old");
  nn::save_checkpoint<float>(path, net.params, nullptr, nullptr, {{"step", "3"}});
  Net other;
  nn::Metadata got = nn::load_checkpoint<float>(path, other.params, nullptr, nullptr);
  const std::string e = error_of([&] { check_basis_fingerprints<float>(other.mlp, got, path); });
  EXPECT_NE(e.find("no basis fingerprints"), std::string::npos) << e;
  EXPECT_NE(e.find("'layers.0'"), std::string::npos) << e;
  EXPECT_NE(e.find("Retrain"), std::string::npos) << e;
  // A model without equivariant layers has nothing to check.
  nn::Rng rng(1);
  nn::Linear<float> plain(3, 2, rng);
  EXPECT_NO_THROW(check_basis_fingerprints<float>(plain, got, path));
  // Fingerprints for another number of layers: refused.
  nn::Metadata fewer;
  add_basis_fingerprints<float>(net.mlp, fewer);
  fewer["basis.layers"] = "2";
  EXPECT_NE(error_of([&] {
              check_basis_fingerprints<float>(other.mlp, fewer, path);
            }).find("fingerprints for 2 equivariant layers, the model has 3"),
            std::string::npos);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace symflow::eq
