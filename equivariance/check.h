// Equivariance-error utilities: how far a function is from commuting with a group action.
//
//   auto f = [&](const eq::RowMatrix& X) { ... return Y; };   // rows in, rows out
//   double err = eq::max_equivariance_error(f, rho_in, rho_out, X);
//
// Rows of X are samples (R, dim_in); the group acts on each row, X -> X rho_in(g)^T, and the
// error is max over all group elements g and entries of |f(X rho_in(g)^T) - f(X) rho_out(g)^T|.
#pragma once

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "equivariance/representation.h"

namespace symflow::eq {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

struct EquivarianceError {
  double max_abs = 0;     // max |f(g x) - g f(x)|
  double max_rel = 0;     // max_abs / max |f(x)|
  int worst_element = 0;  // the group element where max_abs occurs
};

template <class F>
EquivarianceError equivariance_error(F&& f, const Representation& in, const Representation& out,
                                     const RowMatrix& X) {
  if (in.group() != out.group())
    throw std::invalid_argument("equivariance_error: '" + in.name() + "' and '" + out.name() +
                                "' belong to different groups");
  if (X.cols() != in.dim())
    throw std::invalid_argument("equivariance_error: X has " + std::to_string(X.cols()) +
                                " columns, rho_in '" + in.name() + "' has dimension " +
                                std::to_string(in.dim()));
  const RowMatrix Y = f(X);
  if (Y.cols() != out.dim() || Y.rows() != X.rows())
    throw std::invalid_argument("equivariance_error: f returned " + std::to_string(Y.rows()) + "x" +
                                std::to_string(Y.cols()) + ", expected " +
                                std::to_string(X.rows()) + "x" + std::to_string(out.dim()));
  EquivarianceError e;
  double ymax = 0;
  for (Eigen::Index i = 0; i < Y.size(); ++i) ymax = std::max(ymax, std::abs(Y.data()[i]));
  for (int g = 0; g < in.group()->order(); ++g) {
    const RowMatrix Xg = X * in.matrix(g).transpose();
    const RowMatrix D = f(Xg) - Y * out.matrix(g).transpose();
    double m = 0;
    for (Eigen::Index i = 0; i < D.size(); ++i) m = std::max(m, std::abs(D.data()[i]));
    if (m > e.max_abs) {
      e.max_abs = m;
      e.worst_element = g;
    }
  }
  e.max_rel = ymax > 0 ? e.max_abs / ymax : e.max_abs;
  return e;
}

}  // namespace symflow::eq
