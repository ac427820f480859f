// Checkpoints that describe their equivariant bases.
//
// The parameters of an ELinear are coefficients in a basis the program computes (the Fourier
// bases of its representations and the endomorphism bases of the irreps, equivariance/irreps.h);
// the checkpoint holds only the coefficients. If the program that loads a checkpoint computed a
// different basis (another symflow version whose construction changed, a bug fixed), the same
// coefficients would be a different function, silently. So a checkpoint stores, per equivariant
// layer, the fingerprint of its basis (ELinear::basis_fingerprint(): every basis entry rounded to
// kBasisFingerprintQuantum = 1e-6, hashed with its position), and loading compares them.
//
// Metadata keys (the safetensors metadata is a string map):
//   "basis.format"        kBasisFingerprintFormat (the hash scheme and the quantum)
//   "basis.layers"        the number of equivariant layers
//   "basis.<layer path>"  the layer's fingerprint, e.g. "basis.emlp.layers.0" = "3f0c...".
// Layer paths are the module paths of the parameters ("emlp.layers.0.w0" is parameter w0 of
// layer "emlp.layers.0"). A model without equivariant layers stores "basis.layers" = "0" and
// loads any checkpoint, fingerprinted or not.
//
// Example:
//   nn::Metadata meta = {{"step", "100"}};
//   eq::add_basis_fingerprints(model, meta);
//   nn::save_checkpoint("ckpt.safetensors", params, &opt, &ema, meta);
//   ...
//   nn::Metadata got = nn::load_checkpoint("ckpt.safetensors", params, &opt, &ema);
//   eq::check_basis_fingerprints(model, got, "ckpt.safetensors");   // throws on a mismatch
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "nn/checkpoint.h"
#include "nn/module.h"

namespace symflow::eq {

inline constexpr const char* kBasisFingerprintFormat = "fnv1a64-quantum-1e-06-v1";

// (layer path, fingerprint) of every equivariant layer (ELinear) under root, in registration
// order; the root itself is named "(root)" if it is one.
template <class T>
std::vector<std::pair<std::string, std::string>> basis_fingerprints(const nn::Module<T>& root);

// Adds the "basis.*" entries for root to meta.
template <class T>
void add_basis_fingerprints(const nn::Module<T>& root, nn::Metadata& meta);

// Throws std::runtime_error naming `file` and the layer unless every equivariant layer of root
// has its fingerprint in meta, equal to the one computed now. A checkpoint without fingerprints
// is refused when root has equivariant layers (it was written before they were stored, by a
// program whose bases were built differently).
template <class T>
void check_basis_fingerprints(const nn::Module<T>& root, const nn::Metadata& meta,
                              const std::string& file);

}  // namespace symflow::eq
