// PNG rendering of grids (cell value M as grey level, like Guo Fig. 4b).
#pragma once

#include <string>

#include "gridloc/grid.hpp"

namespace gridloc {

// Writes the grid's values as an 8-bit PNG, north (+y) up; occupied cells dark on white.
// Throws Error(kIo) when the file cannot be written.
void WriteGridPng(const Grid& grid, const std::string& path);

}  // namespace gridloc
