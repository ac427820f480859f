#include "equivariance/basis_fingerprint.h"

#include <stdexcept>

#include "equivariance/layers.h"

namespace symflow::eq {
namespace {

template <class T>
void collect(const nn::Module<T>& m, const std::string& path,
             std::vector<std::pair<std::string, std::string>>& out) {
  if (const auto* lin = dynamic_cast<const ELinear<T>*>(&m))
    out.emplace_back(path.empty() ? "(root)" : path, lin->basis_fingerprint());
  for (const auto& [name, child] : m.children())
    collect(*child, path.empty() ? name : path + "." + name, out);
}

const std::string* find(const nn::Metadata& meta, const std::string& key) {
  auto it = meta.find(key);
  return it == meta.end() ? nullptr : &it->second;
}

}  // namespace

template <class T>
std::vector<std::pair<std::string, std::string>> basis_fingerprints(const nn::Module<T>& root) {
  std::vector<std::pair<std::string, std::string>> out;
  collect(root, "", out);
  return out;
}

template <class T>
void add_basis_fingerprints(const nn::Module<T>& root, nn::Metadata& meta) {
  const auto layers = basis_fingerprints(root);
  meta["basis.format"] = kBasisFingerprintFormat;
  meta["basis.layers"] = std::to_string(layers.size());
  for (const auto& [path, fp] : layers) meta["basis." + path] = fp;
}

template <class T>
void check_basis_fingerprints(const nn::Module<T>& root, const nn::Metadata& meta,
                              const std::string& file) {
  const auto layers = basis_fingerprints(root);
  if (layers.empty()) return;  // nothing computed: the parameters are the function
  const std::string where = "checkpoint '" + file + "'";
  const std::string* format = find(meta, "basis.format");
  if (!format)
    throw std::runtime_error(
        where + ": no basis fingerprints, but the model has " + std::to_string(layers.size()) +
        " equivariant layers (the first is '" + layers[0].first +
        "'). The checkpoint was written before symflow recorded the bases its coefficients refer "
        "to, and those bases were built differently then, so its weights would compute a "
        "different function here. Retrain the run (symflow train into a new run folder).");
  if (*format != kBasisFingerprintFormat)
    throw std::runtime_error(where + ": basis fingerprints in format '" + *format +
                             "', this build writes and reads '" + kBasisFingerprintFormat +
                             "'. Load it with the symflow version that wrote it, or retrain.");
  const std::string* count = find(meta, "basis.layers");
  if (!count || *count != std::to_string(layers.size()))
    throw std::runtime_error(where + ": fingerprints for " + (count ? *count : std::string("?")) +
                             " equivariant layers, the model has " + std::to_string(layers.size()) +
                             ". The checkpoint belongs to a different network: retrain.");
  for (const auto& [path, fp] : layers) {
    const std::string* stored = find(meta, "basis." + path);
    if (!stored)
      throw std::runtime_error(where + ": no basis fingerprint for equivariant layer '" + path +
                               "'. The checkpoint belongs to a different network: retrain.");
    if (*stored != fp)
      throw std::runtime_error(
          where + ": equivariant layer '" + path + "' was trained in a basis with fingerprint " +
          *stored + ", this build computes " + fp +
          " for it. The basis construction differs (another symflow version, or a changed "
          "standard library, Eigen or basis code), so the stored coefficients would compute a "
          "different function. Load the checkpoint with the symflow build that wrote it, or "
          "retrain with this one.");
  }
}

#define SYMFLOW_EQ_FINGERPRINT(T)                                                      \
  template std::vector<std::pair<std::string, std::string>> basis_fingerprints<T>(     \
      const nn::Module<T>&);                                                           \
  template void add_basis_fingerprints<T>(const nn::Module<T>&, nn::Metadata&);        \
  template void check_basis_fingerprints<T>(const nn::Module<T>&, const nn::Metadata&, \
                                            const std::string&);
SYMFLOW_EQ_FINGERPRINT(float)
SYMFLOW_EQ_FINGERPRINT(double)
#undef SYMFLOW_EQ_FINGERPRINT

}  // namespace symflow::eq
