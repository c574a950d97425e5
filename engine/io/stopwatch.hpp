// Wall-clock seconds since construction or the last restart (steady clock): the one timer
// the stages, commands and trainer report with.
#pragma once

#include <chrono>

namespace osop {

class Stopwatch {
 public:
  double seconds() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count(); }
  void restart() { start_ = std::chrono::steady_clock::now(); }

 private:
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

}  // namespace osop
