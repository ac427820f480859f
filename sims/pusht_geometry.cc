// Geometry of the T: corners, coverage (Boost.Geometry polygon intersection), distances.
// Boost.Geometry 1.74 trips -Wmaybe-uninitialized inside its rescale policy (a false positive
// in library code); this file holds nothing but thin wrappers over it.
#if defined(__GNUC__) && !defined(__clang__)  // a GCC warning; Clang has no such group
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#define BOOST_ALLOW_DEPRECATED_HEADERS  // Boost 1.74 notes its own deprecated includes
#include <boost/geometry.hpp>
#include <boost/geometry/geometries/point_xy.hpp>
#include <boost/geometry/geometries/polygon.hpp>
#include <boost/geometry/geometries/segment.hpp>
#include <cmath>

#include "sims/pusht.h"

namespace symflow::sims::pusht {

namespace bg = boost::geometry;
using Point = bg::model::d2::point_xy<double>;
using Polygon = bg::model::polygon<Point>;  // clockwise, closed (Boost's defaults)
using MultiPolygon = bg::model::multi_polygon<Polygon>;
using Segment = bg::model::segment<Point>;

// Bar x in [-60, 60], y in [0, 30]; stem x in [-15, 15], y in [30, 120]; counter-clockwise.
const std::array<std::array<double, 2>, 8> kLocalCorners = {
    {{-60, 0}, {60, 0}, {60, 30}, {15, 30}, {15, 120}, {-15, 120}, {-15, 30}, {-60, 30}}};
const std::array<int, 8> kMirrorCorner = {1, 0, 7, 6, 5, 4, 3, 2};

std::array<std::array<double, 2>, 8> corners(const Pose& p) {
  const double c = std::cos(p.theta), s = std::sin(p.theta);
  std::array<std::array<double, 2>, 8> out;
  for (int i = 0; i < 8; ++i) {
    const double x = kLocalCorners[i][0], y = kLocalCorners[i][1];
    out[i] = {p.u + c * x - s * y, p.v + s * x + c * y};
  }
  return out;
}

namespace {
Polygon polygon_of(const Pose& p) {
  Polygon poly;
  for (const auto& q : corners(p)) bg::append(poly.outer(), Point(q[0], q[1]));
  bg::correct(poly);  // closes the ring and orients it the way Boost expects
  return poly;
}
}  // namespace

double overlap(const Pose& a, const Pose& b) {
  // Every point of a T lies within 76.5 px of its centre of gravity: far apart, no overlap.
  const double dx = (a.u - std::sin(a.theta) * kCogY) - (b.u - std::sin(b.theta) * kCogY);
  const double dy = (a.v + std::cos(a.theta) * kCogY) - (b.v + std::cos(b.theta) * kCogY);
  if (dx * dx + dy * dy > 154.0 * 154.0) return 0.0;
  const Polygon pa = polygon_of(a), pb = polygon_of(b);
  MultiPolygon inter;
  bg::intersection(pa, pb, inter);
  return bg::area(inter) / kTArea;
}

double distance_to_t(const Pose& p, double u, double v) {
  return bg::distance(Point(u, v), polygon_of(p));
}

double segment_distance_to_t(const Pose& p, double u0, double v0, double u1, double v1) {
  return bg::distance(Segment(Point(u0, v0), Point(u1, v1)), polygon_of(p));
}

}  // namespace symflow::sims::pusht
