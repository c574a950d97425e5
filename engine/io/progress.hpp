// Progress of a long command, on stderr (stdout stays for results and --json): on a
// terminal a live bar with the rate and the time left, redrawn at most 10 times a second;
// otherwise (a log, CI) a plain line every `log_every_s` seconds and one at the end, so a
// 40-minute run-bop is never silent. OSOP_PROGRESS=0 turns it off, =log forces the plain
// lines, =bar the live bar.
//   Progress p("templates", 92232);
//   for (...) p.update(done);       // or pass p.callback() to an API taking (done, total)
//   p.note("scene 2 image 14: 3 instances, 0.41 s");   // a line above the bar
//   p.finish();                      // "templates: 92232 in 41.0 s (2250/s)"
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdio>
#include <functional>
#include <memory>
#include <string>

namespace osop {

class Progress {
 public:
  explicit Progress(std::string what, size_t total = 0, double log_every_s = 5.0);
  ~Progress();  // finishes an unfinished bar (a newline on a terminal)
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void set_total(size_t total) { total_ = total; }
  void update(size_t done);
  // A finished line (an image's result, a checkpoint) printed above the bar.
  void note(const std::string& line);
  // The closing line: count, time and rate. Called once; later calls do nothing.
  void finish();
  double seconds() const;
  // For APIs that report (done, total).
  std::function<void(size_t, size_t)> callback();

  // "1:05:03", "4:07", "12 s": how a duration is written on the line.
  static std::string format_duration(double s);

 private:
  void draw(bool final_line);
  using Clock = std::chrono::steady_clock;
  std::string what_;
  size_t total_ = 0, done_ = 0;
  double log_every_s_;
  bool enabled_, tty_, finished_ = false, drawn_ = false;
  Clock::time_point t0_, last_draw_;
};

// Progress through named stages (onboarding reports "templates", then "template
// features", ...): one Progress per stage, each finished when the next begins.
class StagedProgress {
 public:
  StagedProgress() = default;
  ~StagedProgress() { close(); }
  void operator()(const char* stage, size_t done, size_t total);
  std::function<void(const char*, size_t, size_t)> callback() {
    return [this](const char* s, size_t d, size_t t) { (*this)(s, d, t); };
  }

 private:
  void close();  // the stage is over: it is complete, whatever it reported last
  std::string stage_;
  size_t total_ = 0;
  std::unique_ptr<Progress> current_;
};

}  // namespace osop
