// Precompiled for every GoogleTest executable (cmake/Plumb.cmake, PLUMB_PCH): the library set
// plus GoogleTest and GoogleMock.
#pragma once

#include "lib.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
