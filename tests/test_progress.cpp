// The progress meter of long commands: what it writes to stderr when stderr is not a
// terminal (a log, CI), and the duration format.
#include <gtest/gtest.h>

#include <cstdlib>

#include "io/progress.hpp"

namespace osop::test {
namespace {

TEST(Progress, DurationsReadAsTime) {
  EXPECT_EQ(Progress::format_duration(12.4), "12 s");
  EXPECT_EQ(Progress::format_duration(247), "4:07");
  EXPECT_EQ(Progress::format_duration(3903), "1:05:03");
}

TEST(Progress, LogGetsPeriodicLinesAndAClosingLine) {
  setenv("OSOP_PROGRESS", "log", 1);  // as in a log, whatever stderr is
  testing::internal::CaptureStderr();
  {
    Progress p("templates", 10, /*log_every_s=*/0.0);  // a line at every update
    p.update(4);
    p.note("an image's line");
    p.update(10);
    p.finish();
    p.finish();  // once only
  }
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("templates: 4/10 (40%)"), std::string::npos) << err;
  EXPECT_NE(err.find("left"), std::string::npos) << "an unfinished line says the time left: " << err;
  EXPECT_NE(err.find("an image's line\n"), std::string::npos) << err;
  EXPECT_NE(err.find("templates: 10 in "), std::string::npos) << err;
  EXPECT_EQ(err.find("templates: 10 in "), err.rfind("templates: 10 in ")) << "one closing line: " << err;
  EXPECT_EQ(err.find('\r'), std::string::npos) << "no terminal control codes in a log";
}

TEST(Progress, QuietBetweenIntervalsAndWhenTurnedOff) {
  setenv("OSOP_PROGRESS", "log", 1);
  testing::internal::CaptureStderr();
  {
    Progress p("slow", 100, 3600.0);
    for (size_t i = 0; i < 100; ++i) p.update(i);
  }
  EXPECT_EQ(testing::internal::GetCapturedStderr(), "") << "no line before the interval, none without finish()";
  setenv("OSOP_PROGRESS", "0", 1);
  testing::internal::CaptureStderr();
  {
    StagedProgress s;
    s("templates", 5, 10);
    s("features", 1, 2);
  }
  EXPECT_EQ(testing::internal::GetCapturedStderr(), "");
  setenv("OSOP_PROGRESS", "log", 1);  // as in a log, whatever stderr is
  testing::internal::CaptureStderr();
  {
    StagedProgress s;
    s("templates", 5, 10);
    s("features", 1, 2);
  }
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("templates: 10 in "), std::string::npos) << "a stage is complete when the next begins: " << err;
  EXPECT_NE(err.find("features: 2 in "), std::string::npos) << err;
}

}  // namespace
}  // namespace osop::test
