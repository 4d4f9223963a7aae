#include "trocar/decompositions.hpp"

template class Eigen::JacobiSVD<trocar::Jacobian>;
template class Eigen::JacobiSVD<Eigen::MatrixXd>;
template class Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>>;
