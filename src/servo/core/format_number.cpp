#include "vs_grasping/format_number.h"

#include <sstream>

namespace vs_grasping
{
namespace servo
{

std::string formatNumber(double v)
{
  std::ostringstream os;
  os << v;
  return os.str();
}

}  // namespace servo
}  // namespace vs_grasping
