#pragma once
// The Eigen decompositions trocar uses on its fixed matrix types, instantiated once in
// decompositions.cpp. Include this header instead of <Eigen/SVD> or <Eigen/Eigenvalues>: an implicit
// instantiation of JacobiSVD or of a 6 x 6 SelfAdjointEigenSolver costs 11-14 s of compile time in
// every translation unit that makes one (measured on these cores: 15.5 s for a file that decomposes
// one Jacobian, 1.8 s with the extern declarations below).

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include "trocar/types.hpp"

//! JacobiSVD of a 6 x n Jacobian (n <= kMaxJoints), column-pivoting QR preconditioner.
extern template class Eigen::JacobiSVD<trocar::Jacobian>;
//! JacobiSVD of a dynamic matrix (least-squares fits, test references).
extern template class Eigen::JacobiSVD<Eigen::MatrixXd>;
//! Eigen-decomposition of a symmetric 6 x 6 matrix (J Jᵀ, Gram matrices of the RCM law).
extern template class Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>>;
