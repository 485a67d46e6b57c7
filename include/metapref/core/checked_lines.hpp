/**
 * @file core/checked_lines.hpp
 * @brief Text logs whose every line carries its own CRC-32, read back with damage detected.
 *        MIT License.
 *
 * A checked line is `<payload><sep><crc>` where <crc> is the CRC-32 of <payload> as 8 lower-case
 * hex digits and <sep> is the log's separator (a space, or a comma for CSV files); in a JSON-lines
 * log (LineFormat::jsonObject()) the payload is a JSON object `{...}` and the line is that object
 * with a last member "crc32":"<crc>" (still one JSON object per line).  Lines are
 * appended whole (one write, then fsync), so a crash can only leave a torn last line: a last line
 * without its newline.  readCheckedLines():
 *  - keeps a last line without newline whose CRC holds (only the newline was lost) and writes the
 *    newline back;
 *  - cuts a torn last line (no newline and a failing CRC) off the file, with a warning, so the
 *    next append starts a fresh line instead of gluing onto the torn one;
 *  - refuses any other line whose CRC fails (a flipped character, two lines joined, a line cut
 *    in the middle of the file) with a FormatError naming the file and the line number.
 * Lines that are exactly one of the `verbatim` texts (a CSV header) are passed through unchecked.
 */
#ifndef METAPREF_CORE_CHECKED_LINES_HPP
#define METAPREF_CORE_CHECKED_LINES_HPP

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <string>
#include <string_view>
#include <vector>

#include "metapref/core/check.hpp"
#include "metapref/core/errors.hpp"
#include "metapref/core/file.hpp"

namespace metapref {

//! How a line carries its CRC-32: after a separator, or as a JSON object's last member.
struct LineFormat {
  char sep = ' ';
  bool json = false;
  constexpr LineFormat(char separator) : sep(separator) {}  // NOLINT: a separator is a format
  //! `{...}` becomes `{...,"crc32":"<crc>"}`.
  static constexpr LineFormat jsonObject() {
    LineFormat f(',');
    f.json = true;
    return f;
  }
};

namespace detail {
inline std::string crcHex(std::string_view payload) {
  char hex[9];
  std::snprintf(hex, sizeof hex, "%08x", static_cast<unsigned>(crc32(payload.data(), payload.size())));
  return std::string(hex, 8);
}
inline constexpr std::string_view kJsonCrc = ",\"crc32\":\"";
}  // namespace detail

//! The checked line of `payload` (no newline); a JSON payload must be an object `{...}`.
inline std::string checkedLine(std::string_view payload, LineFormat f) {
  if (f.json) {
    if (payload.size() < 3 || payload.front() != '{' || payload.back() != '}')
      detail::fail("metapref::checkedLine()", "JSON payload", "an object {...} with members",
                   std::string(payload.substr(0, 40)));
    std::string s(payload.substr(0, payload.size() - 1));
    s += std::string(detail::kJsonCrc) + detail::crcHex(payload) + "\"}";
    return s;
  }
  std::string s(payload);
  s.push_back(f.sep);
  s += detail::crcHex(payload);
  return s;
}

//! The payload of a checked line, or false if its CRC does not match.
inline bool verifyCheckedLine(std::string_view line, LineFormat f, std::string& payload) {
  std::string body;
  std::string_view hex;
  if (f.json) {
    // {<members>,"crc32":"hhhhhhhh"}  ->  {<members>}
    const std::size_t tail = detail::kJsonCrc.size() + 8 + 2;
    if (line.size() < tail + 1 || line.substr(line.size() - 2) != "\"}") return false;
    const std::string_view key = line.substr(line.size() - tail, detail::kJsonCrc.size());
    hex = line.substr(line.size() - 10, 8);
    if (key != detail::kJsonCrc) return false;
    body = std::string(line.substr(0, line.size() - tail)) + "}";
  } else {
    if (line.size() < 9 || line[line.size() - 9] != f.sep) return false;
    body = std::string(line.substr(0, line.size() - 9));
    hex = line.substr(line.size() - 8);
  }
  std::uint32_t v = 0;
  for (char c : hex) {
    int d;
    if (c >= '0' && c <= '9') d = c - '0';
    else if (c >= 'a' && c <= 'f') d = c - 'a' + 10;
    else return false;
    v = (v << 4) | static_cast<std::uint32_t>(d);
  }
  if (v != detail::crc32(body.data(), body.size())) return false;
  payload = std::move(body);
  return true;
}

//! One intact line of a checked log, with its 1-based line number.
struct CheckedLine {
  std::size_t number = 0;
  std::string text;  //!< the payload (the whole line for a verbatim one)
};

//! Where readCheckedLines() reports a cut torn line (default: one line on std::cerr).
using WarningSink = std::function<void(const std::string&)>;

inline void warnOnStderr(const std::string& message) { std::cerr << "metapref: warning: " << message << "\n"; }

/**
 * The intact lines of the checked log at `path` (none if the file does not exist), after the
 * repairs described in the file comment.  `what` names the file's kind in messages.
 * @throws FormatError naming the file and the line for a damaged line; IoError if a repair fails.
 */
inline std::vector<CheckedLine> readCheckedLines(const std::filesystem::path& path, LineFormat format,
                                                 const std::vector<std::string>& verbatim = {},
                                                 const WarningSink& warn = warnOnStderr) {
  constexpr std::string_view where = "metapref::readCheckedLines()";
  std::vector<CheckedLine> out;
  if (!std::filesystem::exists(path)) return out;
  const std::string bytes = readFile(path);
  std::size_t at0 = 0, number = 0;
  while (at0 < bytes.size()) {
    ++number;
    const std::size_t nl = bytes.find('\n', at0);
    const bool last = nl == std::string::npos;
    const std::string_view line(bytes.data() + at0, (last ? bytes.size() : nl) - at0);
    std::string payload;
    bool ok = false;
    for (const std::string& v : verbatim)
      if (line == v) {
        payload = v;
        ok = true;
      }
    if (!ok) ok = verifyCheckedLine(line, format, payload);
    // "`<path>` line <n>" (built by appending: g++ 12 reports a false -Wrestrict on "`" + s).
    std::string at("`");
    at += path.string();
    at += "` line ";
    at += std::to_string(number);
    if (ok) {
      out.push_back({number, std::move(payload)});
      if (last) appendLineDurably(path, "");  // only the newline was lost: write it back
    } else if (last) {
      // A torn last line: cut it off so that the next append starts a line of its own.
      if (::truncate(path.c_str(), static_cast<off_t>(at0)) != 0)
        detail::fail<IoError>(where, "cannot cut the torn last line of " + at + ": " + detail::errnoText());
      warn(at + ": torn last line (" + std::to_string(line.size()) + " bytes, a crash while writing) cut off");
    } else {
      std::string shown(line.substr(0, 80));
      if (line.size() > 80) shown += "...";
      detail::fail<FormatError>(where, at + ": damaged (its CRC-32 does not match; the file was edited or corrupted): \"" +
                                           shown + "\"");
    }
    at0 = last ? bytes.size() : nl + 1;
  }
  return out;
}

}  // namespace metapref

#endif
