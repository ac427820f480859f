// A small language for representations, used by `symflow commutant` and by configuration files.
//
//   expr   := term ('+' term)*          direct sum
//   term   := factor ('*' factor)*      tensor product
//   factor := atom ('^' INT)?           multiple: a^3 = a + a + a
//   atom   := NAME | '(' expr ')'
//   NAME   := trivial | sign | regular | defining | irrep<k> | a name from `named`
//
// `sign` is the sign representation of a one-generator group (C2: g_r -> -1); irrep<k> is the
// k-th computed irrep (irreps.h; irrep0 is trivial). Whitespace is ignored.
// Example: "regular^4+trivial^2", "(defining*sign)^2+irrep3".
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "equivariance/representation.h"

namespace symflow::eq {

// What a specification may build. A string like "regular^99999999" or "(regular*regular)^9" is
// refused with a clear error before anything is allocated, instead of asking for terabytes or
// hours of matrix products. The defaults are far above anything the commutant solver handles.
struct RepLimits {
  int64_t max_dim = int64_t(1) << 16;  // the dimension of every representation built
  // Stored entries: |G| x dim for signed permutations, |G| x dim^2 for dense matrices.
  int64_t max_entries = int64_t(1) << 28;
  // |G| x generators x dim^3: the matrix products of a dense representation's construction checks.
  double max_dense_work = 1e11;
};

// Throws std::invalid_argument naming the position and the token that was wrong, or the
// operation that would exceed `limits`.
Representation parse_representation(const GroupPtr& group, const std::string& spec,
                                    const std::map<std::string, Representation>& named = {},
                                    const RepLimits& limits = {});

}  // namespace symflow::eq
