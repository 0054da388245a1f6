// How the servo's messages print numbers (one format across core and node).
#pragma once

#include <string>

namespace vs_grasping
{
namespace servo
{

/// v as std::ostream prints it by default (6 significant digits, e.g. "0.0123", "1e-05", "inf").
std::string formatNumber(double v);

}  // namespace servo
}  // namespace vs_grasping
