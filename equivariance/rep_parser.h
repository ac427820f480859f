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

#include <map>
#include <string>

#include "equivariance/representation.h"

namespace symflow::eq {

// Throws std::invalid_argument naming the position and the token that was wrong.
Representation parse_representation(const GroupPtr& group, const std::string& spec,
                                    const std::map<std::string, Representation>& named = {});

}  // namespace symflow::eq
