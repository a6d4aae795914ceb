// Precompiled for every library and bench (cmake/Plumb.cmake, PLUMB_PCH): the standard headers
// and Eigen, which nearly every module includes and which dominate its parse time. A source
// file still includes what it uses; a build with -DPLUMB_PCH=OFF checks that it does.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Dense>
