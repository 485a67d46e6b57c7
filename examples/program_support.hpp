/**
 * @file examples/program_support.hpp
 * @brief What the example programs share: one-line errors with exit code 2, number text,
 *        CLI11 validators and the per-family defaults shown by --help.  MIT License.
 *
 * Not part of the library (it needs CLI11); included by collect_data, pretrain and fewshot_pbrl.
 */
#ifndef METAPREF_EXAMPLES_PROGRAM_SUPPORT_HPP
#define METAPREF_EXAMPLES_PROGRAM_SUPPORT_HPP

#include <algorithm>
#include <charconv>
#include <exception>
#include <iostream>
#include <cstdint>
#include <ios>
#include <sstream>
#include <stdexcept>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>
#include <Eigen/Core>

#include <metapref/core/errors.hpp>
#include <metapref/env.hpp>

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

//! Integer flags at least `lo`: "expected >= lo, got V" (CLI11's ranges print the type's limits).
inline CLI::Validator atLeast(std::int64_t lo) {
  return CLI::Validator(
      [lo](std::string& s) -> std::string {
        std::int64_t v = 0;
        const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
        if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return "expected an integer, got " + s;
        if (v < lo) return "expected >= " + std::to_string(lo) + ", got " + s;
        return {};
      },
      ">=" + std::to_string(lo));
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
 * A program's main(): parses the flags, calls afterParse() (family defaults), then run().
 * A bad flag, a BadArgument or a metapref::InvalidArgument prints one line "name: message" and
 * gives exit code 2; any other failure gives 1; --help prints the help and gives 0.
 */
template <class AfterParse, class Run>
int parseAndRun(const char* name, CLI::App& app, int argc, char** argv, AfterParse afterParse, Run run) {
  try {
    app.parse(argc, argv);
    afterParse();
  } catch (const CLI::CallForHelp& e) {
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
  } catch (const std::exception& e) {
    std::cerr << name << ": " << oneLine(e.what()) << "\n";
    return 1;
  }
}

}  // namespace program

#endif
