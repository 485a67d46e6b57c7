/**
 * @file data/npy.hpp
 * @brief NumPy's .npy files (format version 1.0): write and read one array, and the export of
 *        a dataset and its comparisons for Python users.  MIT License.
 *
 * A .npy file (NumPy's documented format, numpy.lib.format): the magic "\x93NUMPY", the format
 * version (1, 0), a little-endian u16 header length, and an ASCII header, the Python dict
 * literal {'descr': '<f8', 'fortran_order': False, 'shape': (N, D), }, padded with spaces and
 * ended by '\n' so that the data starts at a multiple of 64 bytes; then the elements in C
 * (row-major) order.  Element types here: '<f8' (double), '<f4' (float), '<i8' (int64), '|i1'
 * (int8), '|u1' (uint8).  numpy.load() reads these files without pickle.
 *
 * The checksummed .mpds / .mpcmp files stay the exact, resumable form; the export is for
 * inspection (exportNpy: one array per field, every task's rows one after the other).
 */
#ifndef METAPREF_DATA_NPY_HPP
#define METAPREF_DATA_NPY_HPP

#include <bit>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/errors.hpp"
#include "metapref/core/file.hpp"
#include "metapref/data/comparisons.hpp"
#include "metapref/data/dataset.hpp"

namespace metapref::npy {

//! The .npy type code of T ('<f8', '<i8', '|u1', ...).
template <class T>
constexpr const char* descr() {
  if constexpr (std::is_same_v<T, double>) return "<f8";
  else if constexpr (std::is_same_v<T, float>) return "<f4";
  else if constexpr (std::is_same_v<T, std::int64_t>) return "<i8";
  else if constexpr (std::is_same_v<T, std::int8_t>) return "|i1";
  else if constexpr (std::is_same_v<T, std::uint8_t>) return "|u1";
  else static_assert(sizeof(T) == 0, "metapref::npy: unsupported element type");
}

//! One array as read from a file: its type code, its shape and its elements' bytes (C order).
struct Array {
  std::string descr;
  std::vector<std::int64_t> shape;
  std::string bytes;

  //! Number of elements (the product of the shape; 1 for a 0-d array).
  std::int64_t count() const {
    std::int64_t n = 1;
    for (const std::int64_t d : shape) n *= d;
    return n;
  }
  //! The elements as T (throws FormatError if the file holds another type).
  template <class T>
  std::vector<T> values() const {
    if (descr != npy::descr<T>())
      detail::fail<FormatError>("metapref::npy::Array::values()", "element type", npy::descr<T>(), descr);
    std::vector<T> v(static_cast<std::size_t>(count()));
    if (!v.empty()) std::memcpy(v.data(), bytes.data(), v.size() * sizeof(T));
    return v;
  }
};

/**
 * The bytes of a .npy file (version 1.0) holding `data` (count = the product of `shape`
 * elements, C order).  Little-endian hosts only (as the rest of metapref's files).
 */
template <class T>
std::string encode(const T* data, const std::vector<std::int64_t>& shape) {
  static_assert(std::endian::native == std::endian::little, "metapref::npy: little-endian hosts only");
  std::string dims;
  std::int64_t n = 1;
  for (const std::int64_t d : shape) {
    if (d < 0) detail::fail("metapref::npy::encode()", "shape", "non-negative sizes", d);
    dims += std::to_string(d) + ", ";
    n *= d;
  }
  if (shape.size() > 1) dims.erase(dims.size() - 2);  // (N, D); a 1-d shape keeps its comma: (N,)
  else if (shape.size() == 1) dims.pop_back();
  std::string header = "{'descr': '" + std::string(descr<T>()) + "', 'fortran_order': False, 'shape': (" + dims + "), }";
  constexpr std::size_t preamble = 6 + 2 + 2;  // magic, version, u16 header length
  const std::size_t total = (preamble + header.size() + 1 + 63) / 64 * 64;
  header.append(total - preamble - header.size() - 1, ' ');
  header += '\n';
  if (header.size() > 0xffff) detail::fail("metapref::npy::encode()", "header length", "<= 65535", header.size());
  std::string out("\x93NUMPY\x01\x00", 8);
  out += static_cast<char>(header.size() & 0xff);
  out += static_cast<char>(header.size() >> 8);
  out += header;
  out.append(reinterpret_cast<const char*>(data), static_cast<std::size_t>(n) * sizeof(T));
  return out;
}

//! Writes `data` with `shape` to `path` atomically.
template <class T>
void save(const std::filesystem::path& path, const T* data, const std::vector<std::int64_t>& shape) {
  writeFileAtomically(path, encode(data, shape));
}

/**
 * Reads the bytes of a .npy file (versions 1.0 and 2.0, C order, the element types above).
 * @throws FormatError naming `name` if it is not such a file or is truncated.
 */
inline Array decode(std::string_view b, const std::string& name) {
  const std::string where = "metapref::npy::decode(`" + name + "`)";
  if (b.size() < 10 || b.substr(0, 6) != std::string_view("\x93NUMPY", 6))
    detail::fail<FormatError>(where, "not a .npy file (bad magic)", "\\x93NUMPY", std::to_string(b.size()) + " bytes");
  const auto major = static_cast<unsigned char>(b[6]);
  std::size_t len = 0, start = 0;
  if (major == 1) {
    len = static_cast<unsigned char>(b[8]) | (std::size_t{static_cast<unsigned char>(b[9])} << 8);
    start = 10;
  } else if (major == 2 && b.size() >= 12) {
    for (int i = 0; i < 4; ++i) len |= std::size_t{static_cast<unsigned char>(b[8 + i])} << (8 * i);
    start = 12;
  } else {
    detail::fail<FormatError>(where, "format version", "1 or 2", static_cast<int>(major));
  }
  if (b.size() < start + len) detail::fail<FormatError>(where, "file truncated (header)", start + len, b.size());
  const std::string_view h = b.substr(start, len);
  auto valueOf = [&](std::string_view key) -> std::string_view {
    const std::size_t k = h.find("'" + std::string(key) + "'");
    if (k == std::string_view::npos) detail::fail<FormatError>(where, "header key", std::string(key), std::string(h));
    std::size_t v = h.find(':', k);
    if (v == std::string_view::npos) detail::fail<FormatError>(where, "header", "key: value", std::string(h));
    ++v;
    while (v < h.size() && h[v] == ' ') ++v;
    return h.substr(v);
  };
  Array a;
  const std::string_view d = valueOf("descr");
  if (d.empty() || d[0] != '\'') detail::fail<FormatError>(where, "descr", "a quoted type code", std::string(d));
  a.descr = std::string(d.substr(1, d.find('\'', 1) - 1));
  if (valueOf("fortran_order").substr(0, 5) != "False")
    detail::fail<FormatError>(where, "fortran_order", "False", "True");
  const std::string_view s = valueOf("shape");
  if (s.empty() || s[0] != '(') detail::fail<FormatError>(where, "shape", "a tuple", std::string(s));
  std::int64_t cur = -1;
  for (std::size_t i = 1; i < s.size() && s[i] != ')'; ++i) {
    if (s[i] >= '0' && s[i] <= '9') cur = (cur < 0 ? 0 : cur) * 10 + (s[i] - '0');
    else if (s[i] == ',') {
      if (cur >= 0) a.shape.push_back(cur);
      cur = -1;
    }
  }
  if (cur >= 0) a.shape.push_back(cur);
  std::size_t size = 0;
  if (a.descr == "<f8" || a.descr == "<i8") size = 8;
  else if (a.descr == "<f4") size = 4;
  else if (a.descr == "|i1" || a.descr == "|u1") size = 1;
  else detail::fail<FormatError>(where, "element type", "<f8, <f4, <i8, |i1 or |u1", a.descr);
  const auto need = static_cast<std::size_t>(a.count()) * size;
  if (b.size() - start - len != need) detail::fail<FormatError>(where, "data bytes", need, b.size() - start - len);
  a.bytes = std::string(b.substr(start + len));
  return a;
}

//! Reads a .npy file (see decode()).
inline Array load(const std::filesystem::path& path) { return decode(readFile(path), path.string()); }

/**
 * Writes `data` and `comparisons` as .npy arrays into the folder `dir` (created): every task's
 * transitions one after the other, N rows in all:
 *   observations (N, obsDim), actions (N, actDim), rewards (N,), next_observations (N, obsDim)
 *   as float64; terminated, truncated (N,) as uint8; task (N,) int64, the row's task index;
 * and the M comparisons: comparison_task (M,) int64; first, second (M,) int64, the first row of
 * each segment in the arrays above (segment i spans rows first[i] .. first[i] + k - 1, k the
 * set's segment length); label (M,) int8 (0: first preferred, 1: second, 2: equal, 3: skipped).
 * Returns the file names written.
 */
inline std::vector<std::string> exportNpy(const TransitionDataset& data, const ComparisonSet& comparisons,
                                          const std::filesystem::path& dir) {
  comparisons.checkMatches(data);
  std::filesystem::create_directories(dir);
  std::int64_t n = 0;
  for (std::size_t k = 0; k < data.taskCount(); ++k) n += data.taskData(k).size();
  const Eigen::Index obs = data.observationDim(), act = data.actionDim();
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  RowMajor o(n, obs), a(n, act), o2(n, obs);
  std::vector<double> r(static_cast<std::size_t>(n));
  std::vector<std::uint8_t> term(static_cast<std::size_t>(n)), trunc(static_cast<std::size_t>(n));
  std::vector<std::int64_t> task(static_cast<std::size_t>(n)), offset(data.taskCount());
  Eigen::Index row = 0;
  for (std::size_t k = 0; k < data.taskCount(); ++k) {
    const TaskData& d = data.taskData(k);
    offset[k] = row;
    o.middleRows(row, d.size()) = d.observations;
    a.middleRows(row, d.size()) = d.actions;
    o2.middleRows(row, d.size()) = d.nextObservations;
    for (Eigen::Index t = 0; t < d.size(); ++t) {
      const auto i = static_cast<std::size_t>(row + t);
      r[i] = d.rewards(t);
      term[i] = d.terminated[static_cast<std::size_t>(t)];
      trunc[i] = d.truncated[static_cast<std::size_t>(t)];
      task[i] = static_cast<std::int64_t>(k);
    }
    row += d.size();
  }
  std::vector<std::int64_t> ct, first, second;
  std::vector<std::int8_t> label;
  for (std::size_t k = 0; k < comparisons.tasks.size(); ++k)
    for (const ComparisonRecord& c : comparisons.tasks[k]) {
      ct.push_back(static_cast<std::int64_t>(k));
      first.push_back(offset[k] + c.first);
      second.push_back(offset[k] + c.second);
      label.push_back(static_cast<std::int8_t>(c.label));
    }
  const std::int64_t m = static_cast<std::int64_t>(ct.size());
  save(dir / "observations.npy", o.data(), {n, obs});
  save(dir / "actions.npy", a.data(), {n, act});
  save(dir / "rewards.npy", r.data(), {n});
  save(dir / "next_observations.npy", o2.data(), {n, obs});
  save(dir / "terminated.npy", term.data(), {n});
  save(dir / "truncated.npy", trunc.data(), {n});
  save(dir / "task.npy", task.data(), {n});
  save(dir / "comparison_task.npy", ct.data(), {m});
  save(dir / "first.npy", first.data(), {m});
  save(dir / "second.npy", second.data(), {m});
  save(dir / "label.npy", label.data(), {m});
  return {"observations.npy", "actions.npy", "rewards.npy", "next_observations.npy", "terminated.npy",
          "truncated.npy", "task.npy", "comparison_task.npy", "first.npy", "second.npy", "label.npy"};
}

}  // namespace metapref::npy

#endif
