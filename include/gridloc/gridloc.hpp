// Umbrella header of the gridloc public API.
#pragma once

#include "gridloc/beam_table.hpp"
#include "gridloc/carmen.hpp"
#include "gridloc/dataset.hpp"
#include "gridloc/engine.hpp"
#include "gridloc/error.hpp"
#include "gridloc/grid.hpp"
#include "gridloc/kitti.hpp"
#include "gridloc/map_builder.hpp"
#include "gridloc/map_manager.hpp"
#include "gridloc/map_store.hpp"
#include "gridloc/render.hpp"
#include "gridloc/scene.hpp"
#include "gridloc/tiled_map.hpp"
#include "gridloc/trajectory.hpp"
#include "gridloc/types.hpp"
#include "gridloc/weighting.hpp"
