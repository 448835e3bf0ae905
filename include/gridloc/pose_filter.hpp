// Kalman measurement updates of a planar pose estimate (x, y, yaw in the map frame; Rohde §IV:
// fusion of odometry, map matches and GPS). The prediction is the motion model's
// (ComposePose / ComposeCovariance in gridloc/motion_model.hpp), so the pair forms an EKF.
#pragma once

#include <Eigen/Core>

#include "gridloc/dataset.hpp"

namespace gridloc {

struct PoseEstimate {
  Pose2 pose;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();  // m^2, m rad, rad^2
};

// A measurement z of the whole pose with covariance R (map frame); the heading innovation is
// wrapped to (-pi, pi], the covariance updated in Joseph form. Returns the squared Mahalanobis
// distance of the innovation. Throws Error(kInvalidArgument) for a non-finite z, or an estimate
// or R covariance that is not finite, symmetric and positive definite.
double KalmanUpdatePose(PoseEstimate* estimate, const Pose2& z, const Eigen::Matrix3d& R);
// A measurement of the position alone (a GPS fix) with covariance R, like KalmanUpdatePose.
double KalmanUpdatePosition(PoseEstimate* estimate, double x, double y, const Eigen::Matrix2d& R);
// The same measurement with the heading as a consider state (Schmidt): the position moves by the
// optimal gain, the heading and its variance stay as they are, their covariance with the position
// follows (Joseph form with that gain). For fixes whose errors are not independent of one
// another, through which the heading would follow the fixes' wander.
double KalmanUpdatePositionKeepingHeading(PoseEstimate* estimate, double x, double y,
                                          const Eigen::Matrix2d& R);
// The same update on the covariance of a state of five, the pose and two more components kept
// (the Localizer's dead reckoning carries the gyro bias and distance scale errors), from the
// position's innovation (measurement minus estimate); returns the position's correction.
Eigen::Vector2d KalmanUpdatePositionKeepingTheRest(Eigen::Matrix<double, 5, 5>* covariance,
                                                   const Eigen::Vector2d& innovation,
                                                   const Eigen::Matrix2d& R);
// The squared Mahalanobis distance that KalmanUpdatePosition would see, without updating.
double PositionInnovation(const PoseEstimate& estimate, double x, double y,
                          const Eigen::Matrix2d& R);

// The information-weighted mean of two estimates of one increment (Rohde §IV-B: LiDAR and wheel
// odometry fused into u_k) and its covariance; the headings are averaged on the circle. Throws
// Error(kInvalidArgument) for non-finite increments or covariances that are not positive
// definite.
Pose2 FuseIncrements(const Pose2& a, const Eigen::Matrix3d& cov_a, const Pose2& b,
                     const Eigen::Matrix3d& cov_b, Eigen::Matrix3d* covariance);

}  // namespace gridloc
