/**
 * @file examples/program_support.hpp
 * @brief What the example programs share: one-line errors with exit code 2, number text,
 *        CLI11 validators and the per-family defaults shown by --help.  MIT License.
 *
 * Not part of the library (it needs CLI11); included by collect_data, pretrain and fewshot_pbrl.
 */
#ifndef METAPREF_EXAMPLES_PROGRAM_SUPPORT_HPP
#define METAPREF_EXAMPLES_PROGRAM_SUPPORT_HPP

#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <fstream>
#include <ios>
#include <iostream>
#include <limits>
#include <new>
#include <sstream>
#include <string_view>
#include <type_traits>
#include <stdexcept>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>
#include <Eigen/Core>

#include <metapref/core/errors.hpp>
#include <metapref/env.hpp>
#include <metapref/teacher/noisy.hpp>
#include <metapref/version.hpp>

namespace program {

//! A bad argument: printed as one line, exit code 2.
struct BadArgument : std::runtime_error {
  using std::runtime_error::runtime_error;
};

//! The message on one line (newlines become spaces).
inline std::string oneLine(std::string s) {
  for (char& c : s)
    if (c == '\n' || c == '\r') c = ' ';
  return s;
}

//! Shortest default text of a number ("0.25", "1e+06").
inline std::string numText(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

//! A number with `digits` digits after the point.
inline std::string fixed(double v, int digits) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(digits);
  os << v;
  return os.str();
}

//! "256x256x256" (or with another separator): a list of layer widths.
inline std::string listText(const std::vector<Eigen::Index>& v, char sep = 'x') {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? std::string(1, sep) : std::string()) + std::to_string(v[i]);
  return s;
}

// ---- strict numeric flags ----
//
// CLI11 converts "-1" to 18446744073709551615 for an unsigned flag, reads `16,,16` as 16,16 and
// lets nan through its ranges.  These validators read the text themselves (std::from_chars: no
// sign on unsigned types, no overflow, nothing after the number, finite reals only) and say
// "expected ..., got <text>"; CLI11 puts the flag's name in front.  Lists are read whole
// (listOption), so an empty item is an error.

//! The exact text of an integer or real (numText would round 2^64 - 1).
template <class T>
std::string exactText(T v) {
  if constexpr (std::is_integral_v<T>) return std::to_string(v);
  else return numText(static_cast<double>(v));
}

//! Reads a T from the whole of `s`: an error message ("expected ..., got s") or "" with v set.
template <class T>
std::string parseNumber(std::string_view s, T lo, T hi, T& v) {
  static_assert(std::is_arithmetic_v<T>);
  const std::string range = "[" + exactText(lo) + ", " + exactText(hi) + "]";
  const std::string got = s.empty() ? std::string("an empty value") : "`" + std::string(s) + "`";
  const char* kind = std::is_integral_v<T> ? "an integer" : "a finite number";
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec == std::errc::result_out_of_range) return std::string("expected ") + kind + " in " + range + ", got " + got + " (out of range)";
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return std::string("expected ") + kind + " in " + range + ", got " + got;
  if constexpr (std::is_floating_point_v<T>)
    if (!std::isfinite(v)) return std::string("expected ") + kind + " in " + range + ", got " + got;
  if (!(v >= lo && v <= hi)) return std::string("expected ") + kind + " in " + range + ", got " + got;
  return {};
}

//! A flag's value must be a T in [lo, hi] (the whole text; reals must be finite).
template <class T>
CLI::Validator inRange(T lo, T hi) {
  return CLI::Validator(
      [lo, hi](std::string& s) -> std::string {
        T v{};
        return parseNumber<T>(s, lo, hi, v);
      },
      "[" + exactText(lo) + ", " + exactText(hi) + "]");
}

//! Any value of the integer type T (e.g. a seed), read strictly.
template <class T>
CLI::Validator anyOf() {
  return inRange<T>(std::numeric_limits<T>::lowest(), std::numeric_limits<T>::max());
}

//! Integer flags at least `lo`: "expected >= lo, got V".
inline CLI::Validator atLeast(std::int64_t lo) {
  return CLI::Validator(
      [lo](std::string& s) -> std::string {
        std::int64_t v = 0;
        const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
        if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return "expected an integer >= " + std::to_string(lo) + ", got `" + s + "`";
        if (v < lo) return "expected >= " + std::to_string(lo) + ", got " + s;
        return {};
      },
      ">=" + std::to_string(lo));
}

/**
 * A comma-separated list flag ("256,256,256") into `out`: between minCount and maxCount items,
 * each a T in [lo, hi]; an empty item ("16,,16") is an error.  `out`'s value when added is the
 * default shown by --help.  Returns the option (e.g. to mark it required).
 */
template <class T>
CLI::Option* listOption(CLI::App& app, const std::string& name, std::vector<T>& out, const std::string& help, T lo,
                        T hi, std::size_t minCount = 1, std::size_t maxCount = std::numeric_limits<std::size_t>::max()) {
  auto parse = [&out, name, lo, hi, minCount, maxCount](const std::string& text) {
    std::vector<T> items;
    std::size_t begin = 0;
    for (;;) {
      const std::size_t comma = text.find(',', begin);
      const std::string_view item(text.data() + begin, (comma == std::string::npos ? text.size() : comma) - begin);
      T v{};
      const std::string err = parseNumber<T>(item, lo, hi, v);
      if (!err.empty())
        throw CLI::ValidationError(name, "item " + std::to_string(items.size() + 1) + ": " + err + " (in `" + text + "`)");
      items.push_back(v);
      if (comma == std::string::npos) break;
      begin = comma + 1;
    }
    if (items.size() < minCount || items.size() > maxCount) {
      const std::string want = minCount == maxCount ? std::to_string(minCount)
                               : maxCount == std::numeric_limits<std::size_t>::max()
                                   ? "at least " + std::to_string(minCount)
                                   : std::to_string(minCount) + " to " + std::to_string(maxCount);
      throw CLI::ValidationError(name, "expected " + want + " comma-separated numbers, got " +
                                           std::to_string(items.size()) + " (`" + text + "`)");
    }
    out = std::move(items);
  };
  std::string shown;
  for (std::size_t i = 0; i < out.size(); ++i) shown += (i ? "," : "") + exactText(out[i]);
  CLI::Option* o = app.add_option_function<std::string>(name, parse, help);
  if (!shown.empty()) o->default_str(shown);
  return o;
}

//! `--version`: the program's name and the library's version.
inline void addVersion(CLI::App& app, const char* name) {
  app.set_version_flag("--version", std::string(name) + " (metapref " + metapref::version() + ")");
}

// ---- B-Pref's teacher knobs ----

/**
 * The knobs of B-Pref's simulated teacher (NoisyTeacherOptions) as flags: --teacher-beta,
 * --teacher-gamma, --teacher-mistake, --teacher-skip, --teacher-equal.  Each one given replaces
 * the value of the --teacher preset (mistake, noisy, skip, myopic, equal or B-Pref's oracle).
 */
struct TeacherKnobs {
  metapref::NoisyTeacherOptions values;  //!< what the flags read (the preset's fields where not given)
  std::vector<std::string> given;        //!< the knob flags given, in the order above

  static constexpr const char* names[] = {"--teacher-beta", "--teacher-gamma", "--teacher-mistake", "--teacher-skip",
                                          "--teacher-equal"};

  //! Adds the five flags to `app`.
  void add(CLI::App& app) {
    app.add_option(names[0], values.beta, "B-Pref teacher: rationality beta (<= 0: deterministic; the preset's unless given)")
        ->check(inRange(-1e6, 1e6));
    app.add_option(names[1], values.gamma, "B-Pref teacher: myopic discount gamma in (0, 1]")
        ->check(inRange(1e-12, 1.0));
    app.add_option(names[2], values.epsMistake, "B-Pref teacher: probability of a flipped answer")
        ->check(inRange(0.0, 1.0));
    app.add_option(names[3], values.epsSkip, "B-Pref teacher: skip threshold (a fraction of the adaptive margin)")
        ->check(inRange(0.0, 1e6));
    app.add_option(names[4], values.epsEqual, "B-Pref teacher: equal threshold (a fraction of the adaptive margin)")
        ->check(inRange(0.0, 1e6));
  }
  //! After parsing: records which knobs were given.
  void collect(const CLI::App& app) {
    given.clear();
    for (const char* n : names)
      if (app.count(n) > 0) given.emplace_back(n);
  }
  /**
   * The options of the preset `teacher` with the given knobs in place.  A knob given for a
   * teacher without them (`noisyTeacher` false, e.g. the scripted oracle or a person) is a
   * BadArgument naming the knob.
   */
  metapref::NoisyTeacherOptions options(const std::string& teacher, bool noisyTeacher) const {
    if (!noisyTeacher) {
      if (!given.empty())
        throw BadArgument(given.front() + ": expected a B-Pref --teacher (mistake, noisy, skip, myopic, equal), got --teacher " + teacher);
      return {};
    }
    metapref::NoisyTeacherOptions o = metapref::NoisyTeacherOptions::preset(teacher);
    for (const std::string& g : given) {
      if (g == names[0]) o.beta = values.beta;
      if (g == names[1]) o.gamma = values.gamma;
      if (g == names[2]) o.epsMistake = values.epsMistake;
      if (g == names[3]) o.epsSkip = values.epsSkip;
      if (g == names[4]) o.epsEqual = values.epsEqual;
    }
    o.validate();
    return o;
  }
  //! "beta=1,gamma=0.9,...": the given knobs' values ("" if none), for a run's identity.
  std::string text() const {
    std::string s;
    for (const std::string& g : given) {
      const double v = g == names[0]   ? values.beta
                       : g == names[1] ? values.gamma
                       : g == names[2] ? values.epsMistake
                       : g == names[3] ? values.epsSkip
                                       : values.epsEqual;
      char buf[32];
      const auto r = std::to_chars(buf, buf + sizeof buf, v);  // shortest text that reads back as v
      s += (s.empty() ? "" : ",") + g.substr(10) + "=" + std::string(buf, r.ptr);
    }
    return s;
  }
};

// ---- checks before any work ----

//! Physical memory of this machine in bytes (0 if unknown).
inline double physicalMemoryBytes() {
  const long pages = sysconf(_SC_PHYS_PAGES), size = sysconf(_SC_PAGE_SIZE);
  return pages > 0 && size > 0 ? static_cast<double>(pages) * static_cast<double>(size) : 0.0;
}

//! "1.5 GiB", "12 MiB": a byte count for people.
inline std::string bytesText(double n) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"};
  int u = 0;
  while (n >= 1024.0 && u < 6) {
    n /= 1024.0;
    ++u;
  }
  std::ostringstream os;
  os.precision(3);
  os << n << " " << units[u];
  return os.str();
}

/**
 * Refuses, before allocating, what cannot fit: BadArgument "FLAG: WHAT needs at least X of
 * memory, expected at most the machine's Y" when the estimate `bytes` (a lower bound the
 * caller computes in double, so that it cannot overflow) exceeds the physical memory.
 */
inline void checkMemory(const std::string& flag, const std::string& what, double bytes) {
  const double have = physicalMemoryBytes();
  if (have > 0.0 && !(bytes <= have))
    throw BadArgument(flag + ": " + what + " needs at least " + bytesText(bytes) +
                      " of memory, expected at most the machine's " + bytesText(have));
}

//! Parameters of an MLP with the given layer sizes (weights and biases), in double.
inline double mlpParameters(const std::vector<Eigen::Index>& sizes) {
  double n = 0.0;
  for (std::size_t i = 0; i + 1 < sizes.size(); ++i)
    n += static_cast<double>(sizes[i]) * static_cast<double>(sizes[i + 1]) + static_cast<double>(sizes[i + 1]);
  return n;
}

/**
 * Creates the folder `dir` and writes and removes a probe file there, so that an unwritable
 * output fails at the start (BadArgument naming `flag`) rather than after the work.
 */
inline void checkWritableFolder(const std::string& flag, const std::filesystem::path& dir) {
  namespace fs = std::filesystem;
  const fs::path d = dir.empty() ? fs::path(".") : dir;
  std::error_code ec;
  if (fs::exists(d, ec) && !fs::is_directory(d, ec))
    throw BadArgument(flag + ": expected a folder, got the file `" + d.string() + "`");
  fs::create_directories(d, ec);
  if (ec) throw BadArgument(flag + ": cannot create the folder `" + d.string() + "` (" + ec.message() + ")");
  const fs::path probe = d / (".metapref-write-test." + std::to_string(::getpid()));
  bool ok = false;
  {
    std::ofstream f(probe, std::ios::binary | std::ios::trunc);
    ok = f.good() && static_cast<bool>(f << "x") && static_cast<bool>(f.flush());
  }
  fs::remove(probe, ec);
  if (!ok) throw BadArgument(flag + ": cannot write in the folder `" + d.string() + "` (expected a writable folder)");
}

/**
 * "default per --env: 10 (point_mass, reacher); 25 (cheetah_velocity, ...)": a family-dependent
 * default for --help, grouping the families that share a value.  value(FamilyDefaults) -> text.
 */
template <class F>
std::string perFamily(F value) {
  const metapref::EnvironmentRegistry r = metapref::EnvironmentRegistry::builtin();
  std::vector<std::pair<std::string, std::string>> groups;  // value, names
  for (const std::string& n : r.names()) {
    const std::string v = value(r.defaults(n));
    auto it = std::find_if(groups.begin(), groups.end(), [&](const auto& g) { return g.first == v; });
    if (it == groups.end()) groups.emplace_back(v, n);
    else it->second += ", " + n;
  }
  std::string s = "default per --env: ";
  for (std::size_t i = 0; i < groups.size(); ++i)
    s += (i ? "; " : "") + groups[i].first + " (" + groups[i].second + ")";
  return s;
}

//! "cheetah_velocity 500, panda_push 300, ...": the built-in environments' own episode lengths.
inline std::string episodeLengths() {
  const metapref::EnvironmentRegistry r = metapref::EnvironmentRegistry::builtin();
  std::string s;
  for (const std::string& n : r.names())
    s += (s.empty() ? "" : ", ") + n + " " + std::to_string(r.make(n).maxEpisodeSteps());
  return s;
}

/**
 * A program's main(): adds --version, parses the flags, calls afterParse() (family defaults), then run().
 * A bad flag, a BadArgument or a metapref::InvalidArgument prints one line "name: message" and
 * gives exit code 2; any other failure gives 1; --help and --version print and give 0.
 */
template <class AfterParse, class Run>
int parseAndRun(const char* name, CLI::App& app, int argc, char** argv, AfterParse afterParse, Run run) {
  addVersion(app, name);
  try {
    app.parse(argc, argv);
    afterParse();
  } catch (const CLI::Success& e) {  // --help, --version
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << name << ": " << oneLine(e.what()) << " (see --help)\n";
    return 2;
  }
  try {
    return run();
  } catch (const BadArgument& e) {
    std::cerr << name << ": " << oneLine(e.what()) << "\n";
    return 2;
  } catch (const metapref::InvalidArgument& e) {
    std::cerr << name << ": " << oneLine(e.what()) << "\n";
    return 2;
  } catch (const std::bad_alloc&) {
    std::cerr << name << ": out of memory (std::bad_alloc); use smaller sizes\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << name << ": " << oneLine(e.what()) << "\n";
    return 1;
  }
}

}  // namespace program

#endif
