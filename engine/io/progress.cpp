#include "io/progress.hpp"

#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>

namespace osop {

Progress::Progress(std::string what, size_t total, double log_every_s)
    : what_(std::move(what)), total_(total), log_every_s_(log_every_s), t0_(Clock::now()), last_draw_(t0_) {
  const char* env = std::getenv("OSOP_PROGRESS");
  const std::string mode = env ? env : "";
  enabled_ = mode != "0";
  tty_ = mode == "bar" || (mode != "log" && isatty(fileno(stderr)));
}

Progress::~Progress() {
  if (tty_ && drawn_ && !finished_) std::fputc('\n', stderr);
}

double Progress::seconds() const { return std::chrono::duration<double>(Clock::now() - t0_).count(); }

std::string Progress::format_duration(double s) {
  char buf[32];
  if (s < 60) {
    std::snprintf(buf, sizeof buf, "%.0f s", s);
  } else {
    const long t = long(s + 0.5);
    if (t >= 3600)
      std::snprintf(buf, sizeof buf, "%ld:%02ld:%02ld", t / 3600, t / 60 % 60, t % 60);
    else
      std::snprintf(buf, sizeof buf, "%ld:%02ld", t / 60, t % 60);
  }
  return buf;
}

void Progress::update(size_t done) {
  done_ = done;
  if (!enabled_ || finished_) return;
  const double since_draw = std::chrono::duration<double>(Clock::now() - last_draw_).count();
  if (since_draw < (tty_ ? 0.1 : log_every_s_) && !(tty_ && total_ && done == total_)) return;
  draw(false);
}

void Progress::draw(bool final_line) {
  last_draw_ = Clock::now();
  const double t = seconds(), rate = t > 0 ? double(done_) / t : 0;
  std::string line = what_ + ": ";
  if (total_ && !final_line) {
    const double f = std::min(1.0, double(done_) / double(total_));
    if (tty_) {
      const int width = 30, filled = int(width * f);
      line += '[';  // appended piece by piece: GCC 12 warns (-Wrestrict, a false positive) on the operator+ chain
      line.append(size_t(filled), '#').append(size_t(width - filled), '.') += "] ";
    }
    char buf[160];
    std::snprintf(buf, sizeof buf, "%zu/%zu (%.0f%%)  %.3g/s", done_, total_, 100 * f, rate);
    line += buf;
    if (done_ > 0 && done_ < total_) line += "  " + format_duration(double(total_ - done_) / rate) + " left";
  } else {
    char buf[160];
    std::snprintf(buf, sizeof buf, "%zu in %s (%.3g/s)", done_, format_duration(t).c_str(), rate);
    line += buf;
  }
  if (tty_)
    std::fprintf(stderr, "\r\033[K%s%s", line.c_str(), final_line ? "\n" : "");
  else
    std::fprintf(stderr, "%s\n", line.c_str());
  std::fflush(stderr);
  drawn_ = !final_line;
}

void Progress::note(const std::string& line) {
  if (!enabled_) return;
  if (tty_ && drawn_) std::fprintf(stderr, "\r\033[K");
  std::fprintf(stderr, "%s\n", line.c_str());
  if (tty_ && drawn_) draw(false);
  std::fflush(stderr);
}

void Progress::finish() {
  if (finished_) return;
  if (enabled_) draw(true);
  finished_ = true;
  drawn_ = false;
}

std::function<void(size_t, size_t)> Progress::callback() {
  return [this](size_t done, size_t total) {
    set_total(total);
    update(done);
  };
}

void StagedProgress::close() {
  if (!current_) return;
  current_->update(total_);
  current_->finish();
  current_.reset();
}

void StagedProgress::operator()(const char* stage, size_t done, size_t total) {
  if (current_ && stage_ != stage) close();
  if (!current_) {
    stage_ = stage;
    current_ = std::make_unique<Progress>(stage_, total);
  }
  total_ = total;
  current_->set_total(total);
  current_->update(done);
}

}  // namespace osop
