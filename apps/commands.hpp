// The sub-commands of the gridloc CLI that live in their own apps/*.cpp files; gridloc_main.cpp
// dispatches to them.
#pragma once

// `gridloc eval`: errors of an estimated trajectory against ground truth (apps/eval_command.cpp).
int RunEval(int argc, char** argv);

// `gridloc localize`: tracks a log on a tiled map (apps/localize_command.cpp).
int RunLocalize(int argc, char** argv);

// `gridloc odometry`: LiDAR odometry without a map (apps/odometry_command.cpp).
int RunOdometry(int argc, char** argv);
