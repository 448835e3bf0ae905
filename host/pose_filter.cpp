// Kalman measurement updates of a planar pose (include/gridloc/pose_filter.hpp).
#include "gridloc/pose_filter.hpp"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <cmath>
#include <string>

#include "gridloc/error.hpp"

namespace gridloc {
namespace {

void Require(bool ok, const std::string& message) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, "Kalman update: " + message);
}

template <int N>
void RequireCovariance(const Eigen::Matrix<double, N, N>& P, const char* what) {
  Require(P.allFinite(), std::string(what) + " is not finite");
  Require((P - P.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * (1.0 + P.cwiseAbs().maxCoeff()),
          std::string(what) + " is not symmetric");
  Require(Eigen::LLT<Eigen::Matrix<double, N, N>>(P).info() == Eigen::Success,
          std::string(what) + " is not positive definite");
}

// x <- x + K nu with H a selection of the state's first M components (M = 2: position, 3: pose).
template <int M>
double Update(PoseEstimate* e, const Eigen::Matrix<double, M, 1>& nu,
              const Eigen::Matrix<double, M, M>& R) {
  RequireCovariance<3>(e->covariance, "the estimate's covariance");
  RequireCovariance<M>(R, "the measurement covariance");
  const Eigen::Matrix<double, M, 3> H = Eigen::Matrix<double, M, 3>::Identity();
  const Eigen::Matrix3d& P = e->covariance;
  const Eigen::Matrix<double, M, M> S = H * P * H.transpose() + R;
  const Eigen::Matrix<double, 3, M> K = P * H.transpose() * S.inverse();
  const Eigen::Vector3d dx = K * nu;
  e->pose = {e->pose.x + dx(0), e->pose.y + dx(1), std::remainder(e->pose.yaw + dx(2), 2 * M_PI)};
  const Eigen::Matrix3d IK = Eigen::Matrix3d::Identity() - K * H;  // Joseph form
  const Eigen::Matrix3d Pn = IK * P * IK.transpose() + K * R * K.transpose();
  e->covariance = 0.5 * (Pn + Pn.transpose());
  return nu.dot(S.ldlt().solve(nu));
}

// A position measurement on a state of N components whose first two are the position, the others
// kept (Schmidt consider states): the position's rows of the optimal gain, the others zero, P in
// Joseph form with that gain. Returns the position's correction; d2: the squared Mahalanobis
// distance of the innovation.
template <int N>
Eigen::Vector2d UpdateKeepingTheRest(Eigen::Matrix<double, N, N>* P, const Eigen::Vector2d& nu,
                                     const Eigen::Matrix2d& R, double* d2 = nullptr) {
  using MatrixN = Eigen::Matrix<double, N, N>;
  RequireCovariance<N>(*P, "the estimate's covariance");
  RequireCovariance<2>(R, "the measurement covariance");
  const Eigen::Matrix2d S = P->template topLeftCorner<2, 2>() + R;
  Eigen::Matrix<double, N, 2> K = Eigen::Matrix<double, N, 2>::Zero();
  K.template topRows<2>() = P->template topLeftCorner<2, 2>() * S.inverse();
  MatrixN IK = MatrixN::Identity();
  IK.template leftCols<2>() -= K;
  const MatrixN Pn = IK * *P * IK.transpose() + K * R * K.transpose();
  *P = 0.5 * (Pn + Pn.transpose());
  if (d2 != nullptr) *d2 = nu.dot(S.ldlt().solve(nu));
  return K.template topRows<2>() * nu;
}

}  // namespace

double KalmanUpdatePose(PoseEstimate* e, const Pose2& z, const Eigen::Matrix3d& R) {
  Require(std::isfinite(z.x) && std::isfinite(z.y) && std::isfinite(z.yaw),
          "non-finite pose measurement");
  const Eigen::Vector3d nu(z.x - e->pose.x, z.y - e->pose.y,
                           std::remainder(z.yaw - e->pose.yaw, 2.0 * M_PI));
  return Update<3>(e, nu, R);
}

double KalmanUpdatePosition(PoseEstimate* e, double x, double y, const Eigen::Matrix2d& R) {
  Require(std::isfinite(x) && std::isfinite(y), "non-finite position measurement");
  return Update<2>(e, Eigen::Vector2d(x - e->pose.x, y - e->pose.y), R);
}

double KalmanUpdatePositionKeepingHeading(PoseEstimate* e, double x, double y,
                                          const Eigen::Matrix2d& R) {
  Require(std::isfinite(x) && std::isfinite(y), "non-finite position measurement");
  double d2 = 0.0;
  const Eigen::Vector2d dx = UpdateKeepingTheRest<3>(
      &e->covariance, Eigen::Vector2d(x - e->pose.x, y - e->pose.y), R, &d2);
  e->pose.x += dx(0);
  e->pose.y += dx(1);
  return d2;
}

Eigen::Vector2d KalmanUpdatePositionKeepingTheRest(Eigen::Matrix<double, 5, 5>* covariance,
                                                   const Eigen::Vector2d& innovation,
                                                   const Eigen::Matrix2d& R) {
  Require(innovation.allFinite(), "non-finite position innovation");
  return UpdateKeepingTheRest<5>(covariance, innovation, R);
}

double PositionInnovation(const PoseEstimate& e, double x, double y, const Eigen::Matrix2d& R) {
  Require(std::isfinite(x) && std::isfinite(y), "non-finite position measurement");
  RequireCovariance<2>(R, "the measurement covariance");
  const Eigen::Vector2d nu(x - e.pose.x, y - e.pose.y);
  const Eigen::Matrix2d S = e.covariance.topLeftCorner<2, 2>() + R;
  return nu.dot(S.ldlt().solve(nu));
}

Pose2 FuseIncrements(const Pose2& a, const Eigen::Matrix3d& cov_a, const Pose2& b,
                     const Eigen::Matrix3d& cov_b, Eigen::Matrix3d* covariance) {
  Require(std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.yaw) && std::isfinite(b.x) &&
              std::isfinite(b.y) && std::isfinite(b.yaw),
          "non-finite increment");
  RequireCovariance<3>(cov_a, "the first increment's covariance");
  RequireCovariance<3>(cov_b, "the second increment's covariance");
  const Eigen::Matrix3d ia = cov_a.inverse(), ib = cov_b.inverse();
  const Eigen::Matrix3d P = (ia + ib).inverse();
  // Headings relative to a's, so that the mean does not straddle the wrap.
  const Eigen::Vector3d m =
      P * (ia * Eigen::Vector3d(a.x, a.y, 0.0) +
           ib * Eigen::Vector3d(b.x, b.y, std::remainder(b.yaw - a.yaw, 2 * M_PI)));
  if (covariance != nullptr) *covariance = 0.5 * (P + P.transpose());
  return {m(0), m(1), std::remainder(a.yaw + m(2), 2.0 * M_PI)};
}

}  // namespace gridloc
