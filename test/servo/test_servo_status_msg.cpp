// The status constants of msg/ServoStatus.msg mirror vs_grasping::servo::StatusCode
// (include/vs_grasping/servo_status.h) exactly: same names, same numbers, none missing on either
// side. Two checks: each constant of the generated header against the enum (a constant missing
// from the .msg does not compile), and the .msg text parsed against the enum's names (catches a
// constant added to only one side).
#include <cstdint>
#include <fstream>
#include <map>
#include <regex>
#include <string>
#include <type_traits>

#include <gtest/gtest.h>

#include <vs_grasping/ServoStatus.h>
#include <vs_grasping/VisualServoAction.h>

#include "vs_grasping/servo_status.h"

using vs_grasping::servo::StatusCode;
using vs_grasping::servo::toString;

#define VS_SERVO_CODES(X)                                                                           \
  X(IDLE) X(RUNNING) X(SUCCESS) X(UNKNOWN_CLASS) X(NOT_DETECTED) X(NO_PREGRASP) X(PLANNING_FAILED) \
  X(MARKER_LOST) X(SERVO_TIMEOUT) X(KINEMATIC_LIMIT) X(GRASP_FAILED) X(BUSY) X(PREEMPTED)          \
  X(NO_TARGET) X(NO_JOINT_STATE) X(INVALID_GOAL)

TEST(ServoStatusMsg, GeneratedConstantsEqualTheEnum)
{
#define VS_CHECK(name)                                                                     \
  EXPECT_EQ(static_cast<int>(vs_grasping::ServoStatus::name), static_cast<int>(StatusCode::name)) \
      << #name;                                                                            \
  EXPECT_STREQ(#name, toString(StatusCode::name));
  VS_SERVO_CODES(VS_CHECK)
#undef VS_CHECK
}

TEST(ServoStatusMsg, MsgFileAndEnumHaveTheSameConstants)
{
  std::ifstream f(VS_GRASPING_SERVO_STATUS_MSG);
  ASSERT_TRUE(f.good()) << VS_GRASPING_SERVO_STATUS_MSG;
  const std::regex constant(R"(^\s*int8\s+([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(-?[0-9]+))");
  std::map<std::string, int> in_msg;
  std::string line;
  while (std::getline(f, line))
  {
    std::smatch m;
    if (std::regex_search(line, m, constant))
      EXPECT_TRUE(in_msg.emplace(m[1], std::stoi(m[2])).second) << "duplicate constant " << m[1];
  }
  std::map<std::string, int> in_enum;
  for (int v = -128; v <= 127; ++v)
  {
    const std::string name = toString(static_cast<StatusCode>(v));
    if (name != "UNKNOWN_CODE")
      in_enum.emplace(name, v);
  }
  EXPECT_EQ(16u, in_enum.size()) << "the enum changed: update VS_SERVO_CODES in this test";
  for (const auto& kv : in_enum)
  {
    auto it = in_msg.find(kv.first);
    if (it == in_msg.end())
      ADD_FAILURE() << kv.first << " = " << kv.second << " is in servo_status.h but not in ServoStatus.msg";
    else
      EXPECT_EQ(kv.second, it->second) << kv.first;
  }
  for (const auto& kv : in_msg)
    EXPECT_TRUE(in_enum.count(kv.first)) << kv.first << " = " << kv.second
                                         << " is in ServoStatus.msg but not in servo_status.h";
}

TEST(ServoStatusMsg, ActionCodesAreInt8LikeTheEnum)
{
  EXPECT_TRUE((std::is_same<decltype(vs_grasping::VisualServoResult::code), std::int8_t>::value));
  EXPECT_TRUE((std::is_same<decltype(vs_grasping::VisualServoFeedback::code), std::int8_t>::value));
  EXPECT_TRUE((std::is_same<decltype(vs_grasping::ServoStatus::code), std::int8_t>::value));
  EXPECT_TRUE((std::is_same<std::underlying_type<StatusCode>::type, std::int8_t>::value));
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
