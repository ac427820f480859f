// The JSON specification of a commutant problem, as read by `symflow commutant --json FILE`
// (docs/equivariance.md):
//
//   {"group": "D4"                                        a name (group_by_name), or
//             | {"name": "G", "permutations": [[1, 0], ...]}   generators as permutations, or
//             | {"name": "G", "matrices": [[[0, -1], [1, 0]], ...]},   orthogonal matrices,
//    "reps": {"obs": {"signed_perms": [{"perm": [...], "sign": [...]}, ...]},   one per generator
//             "R": {"matrices": [...]},                                          one per generator
//             "hid": "regular^8+obs"},          the syntax of rep_parser.h, read after all
//                                                the generator entries (so it may use them)
//    "in": "obs+trivial^8", "out": "act", "method": "all"}     all optional
//
// Every number is checked before it is converted (an index must be an integer in range, a matrix
// entry a finite number), and every size against limits, so a hostile file gets a clear error
// naming the file and the field ("spec.json: reps.x.signed_perms[0].sign: ...") instead of
// undefined behaviour or an allocation of terabytes.
#pragma once

#include <map>
#include <string>

#include "equivariance/group.h"
#include "equivariance/rep_parser.h"
#include "equivariance/representation.h"

namespace symflow::eq {

struct CommutantSpec {
  GroupPtr group;
  std::map<std::string, Representation> reps;  // the named representations of "reps"
  std::string in, out, method;                 // "" when the file does not give them
};

// Largest generator accepted from JSON: permutations of this many points, matrices of this size.
constexpr int kMaxJsonPermutationSize = 1 << 16;
constexpr int kMaxJsonMatrixSize = 64;

// Parses the contents of a specification file; `source` (the file name) starts every error
// message. Groups close within `max_order` elements (the --max-order of the command), and the
// representations of "reps" obey `limits`. Throws std::invalid_argument for anything malformed
// (including text that is not JSON).
CommutantSpec parse_commutant_spec(const std::string& text, const std::string& source,
                                   int max_order = Group::kDefaultMaxOrder,
                                   const RepLimits& limits = {});

}  // namespace symflow::eq
