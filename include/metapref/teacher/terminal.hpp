/**
 * @file teacher/terminal.hpp
 * @brief A person at a terminal as a SessionTeacher: both segments as text plots, one key per
 *        answer, every answer logged durably before it is used.  MIT License.
 *
 * Keys: `1` left (first) is better, `2` right (second) is better, `=` about equal, `s` can't
 * tell (skip), `q` stop feedback for the run (FeedbackSession::stop; the session's remaining
 * queries come back Skipped).  Other bytes are ignored.  The end of the input (a closed
 * terminal) throws IoError without logging a stop, like a crash: the answers so far are in the
 * log and a restart asks only the rest.
 * Keys are read byte by byte from a file descriptor (standard input by default, or a pty /
 * pipe in tests); when it is a terminal it is switched to non-canonical, no-echo mode for the
 * session and restored afterwards.  The screen goes to the given std::ostream (the library
 * itself prints nothing: the caller chooses the stream).
 *
 * Answers go to a HumanLabelLog (teacher/human_log.hpp) before they are used, so a restarted
 * run does not ask again what was answered, and a `q` is remembered across restarts.
 */
#ifndef METAPREF_TEACHER_TERMINAL_HPP
#define METAPREF_TEACHER_TERMINAL_HPP

#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <ostream>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "metapref/core/check.hpp"
#include "metapref/core/random.hpp"
#include "metapref/teacher/concepts.hpp"
#include "metapref/teacher/human_log.hpp"
#include "metapref/teacher/render.hpp"

namespace metapref {

struct TerminalTeacherOptions {
  int inputFd = 0;                  //!< where keys are read from
  std::filesystem::path logPath;    //!< the JSON-lines answer log ("" keeps it in memory)
  std::int64_t budget = 0;          //!< the run's whole feedback budget, for the progress line (0: unknown)
  int plotWidth = 30;               //!< characters per plot
  int plotHeight = 15;              //!< rows per plot
  bool clearScreen = true;          //!< ANSI clear before each comparison
  std::optional<SceneCircle> target;  //!< the task's target drawn for the person (std::nullopt: hidden)

  void validate() const {
    constexpr std::string_view where = "metapref::TerminalTeacherOptions::validate()";
    if (inputFd < 0) detail::fail(where, "inputFd", ">= 0", inputFd);
    if (budget < 0) detail::fail(where, "budget", ">= 0", budget);
    detail::checkRange(where, "plotWidth", plotWidth, 12, 400);
    detail::checkRange(where, "plotHeight", plotHeight, 3, 200);
    if (target && (!target->center.allFinite() || !std::isfinite(target->radius) || target->radius < 0))
      detail::fail(where, "target", "a finite centre and radius >= 0", target->center.transpose());
  }
};

class TerminalTeacher {
 public:
  using Options = TerminalTeacherOptions;

  /**
   * @param scenes how to draw a step (sceneFunction(env), or noScenes());
   * @param out the terminal's output stream (kept by reference: it must outlive the teacher).
   */
  TerminalTeacher(SceneFunction scenes, std::ostream& out, Options options = {})
      : scenes_(std::move(scenes)), out_(&out), options_(std::move(options)) {
    options_.validate();
    log_ = std::make_shared<HumanLabelLog>(options_.logPath);
  }

  const HumanLabelLog& log() const { return *log_; }

  //! Asks the person about every query not answered in the log yet.
  FeedbackSession labelSession(std::span<const Comparison> queries, Rng& /*rng*/) {
    FeedbackSession fb;
    fb.labels.assign(queries.size(), Label::Skipped);
    const HumanLabelLog::Resume r = log_->resume(queries);
    for (std::size_t i = 0; i < queries.size(); ++i)
      if (r.answers[i]) fb.labels[i] = *r.answers[i];
    if (log_->stopped()) {
      fb.stop = true;
      return fb;
    }
    RawMode raw(options_.inputFd);
    const auto n = static_cast<std::int64_t>(queries.size());
    for (std::size_t i = 0; i < queries.size(); ++i) {
      if (r.answers[i]) continue;
      draw(queries[i], r.session, static_cast<std::int64_t>(i), n);
      const int key = readKey();
      if (key < 0)  // a closed terminal is no answer: nothing is logged, a restart asks again
        detail::fail<IoError>("metapref::TerminalTeacher::labelSession()",
                              "the input ended during a session; its answers so far are in the log");
      if (key == 'q') {
        log_->appendStop(r.session);
        *out_ << "Feedback stopped for this run.\n" << std::flush;
        fb.stop = true;
        return fb;
      }
      const Label l = key == '1' ? Label::FirstPreferred
                      : key == '2' ? Label::SecondPreferred
                      : key == '=' ? Label::Equal
                                   : Label::Skipped;
      log_->append({r.session, static_cast<std::int64_t>(i), n, queries[i].first.start, queries[i].second.start, l});
      fb.labels[i] = l;
    }
    *out_ << "Session " << r.session + 1 << " done; training...\n" << std::flush;
    return fb;
  }

 private:
  // Non-canonical, no-echo mode on a terminal for the lifetime of the object.
  struct RawMode {
    int fd;
    bool active = false;
    termios saved{};
    explicit RawMode(int f) : fd(f) {
      if (!::isatty(fd) || ::tcgetattr(fd, &saved) != 0) return;
      termios t = saved;
      t.c_lflag &= static_cast<tcflag_t>(~(ICANON | ECHO));
      t.c_cc[VMIN] = 1;
      t.c_cc[VTIME] = 0;
      active = ::tcsetattr(fd, TCSANOW, &t) == 0;
    }
    ~RawMode() {
      if (active) ::tcsetattr(fd, TCSANOW, &saved);
    }
    RawMode(const RawMode&) = delete;
    RawMode& operator=(const RawMode&) = delete;
  };

  // The next answer key ('1', '2', '=', 's', 'q'), or -1 at the end of the input.
  int readKey() {
    for (;;) {
      unsigned char c = 0;
      const ssize_t got = ::read(options_.inputFd, &c, 1);
      if (got < 0 && errno == EINTR) continue;
      if (got <= 0) return -1;
      if (c == '1' || c == '2' || c == '=' || c == 's' || c == 'q') return c;
      if (c == 'S' || c == 'Q') return c + ('a' - 'A');
    }
  }

  void draw(const Comparison& q, std::int64_t session, std::int64_t index, std::int64_t n) {
    const auto left = textPlot(segmentScenes(q.first, scenes_), options_.plotWidth, options_.plotHeight, options_.target);
    const auto right = textPlot(segmentScenes(q.second, scenes_), options_.plotWidth, options_.plotHeight, options_.target);
    if (options_.clearScreen) *out_ << "\x1b[2J\x1b[H";
    *out_ << "Session " << session + 1 << ": comparison " << index + 1 << " of " << n << " | answered "
          << log_->answeredCount();
    if (options_.budget > 0) *out_ << " of " << options_.budget;
    *out_ << " in total\n"
          << sideBySide(left, right)
          << "S start  E end  . path  a-d poses over time  o bodies  # walls"
          << (options_.target ? "  G+ target (at the edge: out of view)" : "") << "\n"
          << "Which is better?  [1] left  [2] right  [=] about equal  [s] can't tell  [q] stop feedback\n"
          << std::flush;
  }

  SceneFunction scenes_;
  std::ostream* out_;
  Options options_;
  std::shared_ptr<HumanLabelLog> log_;
};

}  // namespace metapref

#endif
