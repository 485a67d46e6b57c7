/**
 * @file meta/checkpoint.hpp
 * @brief The meta-learning checkpoint: initial parameters, inner learning rates (with their
 *        policy), the architecture and the outer optimiser's state in one versioned binary file.
 *        MIT License.
 *
 * Layout (little-endian), format version 2:
 *   magic "MPMETACK" (8 bytes), u32 version, u64 total file size,
 *   string task family (the registry name of the tasks it was meta-trained on, may be empty),
 *   string scalar ("float" / "double"), u32 sizeof(scalar),
 *   u32 n, i64 layer sizes[n], string hidden activation, f64 its slope (LeakyReLU, else 0),
 *   string output activation, f64 its slope, i64 ensemble size E, string likelihood,
 *   string learner, string inner-rate policy, u8 positive rates, i32 inner steps K,
 *   i64 outer steps taken, i64 |theta|, theta, i64 |rates|, raw rates, Adam state,
 *   u32 CRC-32 of everything before it.
 * Version 1 is the same without the task-family string; it is still read (as an empty family).
 * Files are written with writeFileAtomically().  Reading parses the whole file into a
 * temporary MetaCheckpoint; callers commit it only after every check passed.
 */
#ifndef METAPREF_META_CHECKPOINT_HPP
#define METAPREF_META_CHECKPOINT_HPP

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/errors.hpp"
#include "metapref/core/file.hpp"
#include "metapref/nn/optimizer.hpp"

namespace metapref {

//! The current checkpoint format version.
inline constexpr std::uint32_t metaCheckpointVersion = 2;
//! The oldest format version loadMetaCheckpoint() still reads.
inline constexpr std::uint32_t metaCheckpointOldestVersion = 1;

namespace detail {
inline constexpr char metaCheckpointMagic[9] = "MPMETACK";

template <class S>
std::string scalarName() {
  if constexpr (std::is_same_v<S, float>)
    return "float";
  else if constexpr (std::is_same_v<S, double>)
    return "double";
  else
    return "scalar" + std::to_string(sizeof(S));
}
template <class A>
double activationSlope(const A& a) {
  if constexpr (requires { a.slope; })
    return a.slope;
  else
    return 0.0;
}
//! Bytes as printable text: \xNN for anything outside printable ASCII (and for `"`, `\`).
inline std::string escapedBytes(std::string_view b) {
  static constexpr char hex[] = "0123456789abcdef";
  std::string s;
  for (const char ch : b) {
    const auto c = static_cast<unsigned char>(ch);
    if (c >= 0x20 && c < 0x7f && c != '"' && c != '\\') {
      s += ch;
    } else {
      s += "\\x";
      s += hex[c >> 4];
      s += hex[c & 15];
    }
  }
  return s;
}
template <class T>
std::string nameOf(const T& t) {
  if constexpr (requires { t.name(); })
    return std::string(t.name());
  else
    return "unnamed";
}
}  // namespace detail

namespace detail {
/**
 * Reads an nn::Adam state.  A state that never stepped (no moments) is rebuilt from its options
 * here instead of through Adam::load(), which would pass a null pointer to memcpy for the empty
 * moment arrays (undefined behaviour that the sanitizer build reports).
 */
template <class S>
void loadAdamState(BinaryReader& r, nn::Adam<S>& adam, Eigen::Index expectedSize) {
  BinaryReader peek = r;
  typename nn::Adam<S>::Options o;
  o.learningRate = peek.get<double>();
  o.beta1 = peek.get<double>();
  o.beta2 = peek.get<double>();
  o.epsilon = peek.get<double>();
  const auto t = peek.get<std::int64_t>();
  const auto n = peek.get<std::int64_t>();
  if (n != 0) {
    adam.load(r, expectedSize);
    return;
  }
  try {
    o.validate();
  } catch (const InvalidArgument& e) {
    fail<FormatError>(r.where(), std::string("Adam options: ") + e.what());
  }
  if (t != 0) fail<FormatError>(r.where(), "Adam state size", expectedSize, n);
  r = peek;
  adam = nn::Adam<S>(o);
}
}  // namespace detail

//! What a checkpoint says about the reward model it belongs to.
struct ModelArchitecture {
  std::vector<std::int64_t> sizes;  //!< layer sizes {in, hidden..., out}
  std::string hidden;               //!< hidden activation name
  double hiddenSlope = 0.0;         //!< LeakyReLU slope of the hidden layers (else 0)
  std::string output;               //!< output activation name
  double outputSlope = 0.0;         //!< slope of the output activation (else 0)
  std::int64_t members = 0;         //!< ensemble size E
  std::string scalar;               //!< "float" or "double"
  std::string likelihood;           //!< the likelihood policy's name

  //! The architecture of a reward model.
  template <class Model>
  static ModelArchitecture of(const Model& model) {
    ModelArchitecture a;
    for (auto s : model.net().sizes()) a.sizes.push_back(static_cast<std::int64_t>(s));
    a.hidden = model.net().hiddenActivation().name();
    a.hiddenSlope = detail::activationSlope(model.net().hiddenActivation());
    a.output = model.net().outputActivation().name();
    a.outputSlope = detail::activationSlope(model.net().outputActivation());
    a.members = static_cast<std::int64_t>(model.members());
    a.scalar = detail::scalarName<typename Model::Scalar>();
    a.likelihood = detail::nameOf(model.likelihood());
    return a;
  }
  //! "[43, 256, 1]".
  std::string sizesText() const {
    std::ostringstream os;
    os << '[';
    for (std::size_t i = 0; i < sizes.size(); ++i) os << (i ? ", " : "") << sizes[i];
    os << ']';
    return os.str();
  }
};

/**
 * Throws FormatError ("other architecture: <field>, expected <mine>, got <file's>") naming the
 * first field where a checkpoint's architecture differs from the caller's model.
 */
inline void checkArchitecture(std::string_view where, const ModelArchitecture& mine, const ModelArchitecture& a) {
  auto mismatch = [&](const char* what, const auto& expected, const auto& got) {
    detail::fail<FormatError>(where, std::string("other architecture: ") + what, expected, got);
  };
  if (a.sizes != mine.sizes) mismatch("layer sizes", mine.sizesText(), a.sizesText());
  if (a.hidden != mine.hidden) mismatch("hidden activation", mine.hidden, a.hidden);
  if (a.hiddenSlope != mine.hiddenSlope) mismatch("hidden activation slope", mine.hiddenSlope, a.hiddenSlope);
  if (a.output != mine.output) mismatch("output activation", mine.output, a.output);
  if (a.outputSlope != mine.outputSlope) mismatch("output activation slope", mine.outputSlope, a.outputSlope);
  if (a.members != mine.members) mismatch("ensemble size", mine.members, a.members);
  if (a.scalar != mine.scalar) mismatch("scalar type", mine.scalar, a.scalar);
  if (a.likelihood != mine.likelihood) mismatch("likelihood", mine.likelihood, a.likelihood);
}

/**
 * Throws FormatError ("other task family, expected <expected>, got <file's>") if a checkpoint
 * records a task family other than `expected`.  An empty recorded family (a version-1 file, or a
 * writer that did not set it) is accepted: the caller cannot tell and may check elsewhere.
 */
inline void checkTaskFamily(std::string_view where, std::string_view expected, std::string_view recorded) {
  if (!recorded.empty() && recorded != expected)
    detail::fail<FormatError>(where, "other task family", std::string(expected), std::string(recorded));
}

/**
 * Everything a meta-training run keeps.
 * @tparam S the reward model's scalar type.
 */
template <class S>
struct MetaCheckpoint {
  using Vector = Eigen::Matrix<S, Eigen::Dynamic, 1>;
  ModelArchitecture architecture;  //!< the reward model
  std::string taskFamily;          //!< tasks it was meta-trained on (registry name); empty if unknown
  std::string learner;             //!< e.g. "maml_second_order"
  std::string innerLr;             //!< e.g. "per_tensor"
  bool positiveRates = false;      //!< rates stored as log(a)
  int innerSteps = 1;              //!< K
  std::int64_t outerSteps = 0;     //!< outer steps taken
  Vector theta;                    //!< initial parameters
  Vector rates;                    //!< raw inner rates (a, or log a with positiveRates)
  nn::Adam<S> optimizer;           //!< the outer optimiser's state
};

//! The bytes of a checkpoint file (what saveMetaCheckpoint() writes).
template <class S>
std::string encodeMetaCheckpoint(const MetaCheckpoint<S>& c) {
  BinaryWriter w;
  w.putArray(detail::metaCheckpointMagic, 8);
  w.put<std::uint32_t>(metaCheckpointVersion);
  w.put<std::uint64_t>(0);  // total size, patched below
  const auto& a = c.architecture;
  w.putString(c.taskFamily);
  w.putString(a.scalar);
  w.put<std::uint32_t>(static_cast<std::uint32_t>(sizeof(S)));
  w.put<std::uint32_t>(static_cast<std::uint32_t>(a.sizes.size()));
  w.putArray(a.sizes.data(), a.sizes.size());
  w.putString(a.hidden);
  w.put<double>(a.hiddenSlope);
  w.putString(a.output);
  w.put<double>(a.outputSlope);
  w.put<std::int64_t>(a.members);
  w.putString(a.likelihood);
  w.putString(c.learner);
  w.putString(c.innerLr);
  w.put<std::uint8_t>(c.positiveRates ? 1 : 0);
  w.put<std::int32_t>(c.innerSteps);
  w.put<std::int64_t>(c.outerSteps);
  w.put<std::int64_t>(c.theta.size());
  w.putArray(c.theta.data(), static_cast<std::size_t>(c.theta.size()));
  w.put<std::int64_t>(c.rates.size());
  w.putArray(c.rates.data(), static_cast<std::size_t>(c.rates.size()));
  c.optimizer.save(w);
  std::string bytes = w.bytes();
  const std::uint64_t total = bytes.size() + sizeof(std::uint32_t);
  std::memcpy(bytes.data() + 12, &total, sizeof total);
  const std::uint32_t crc = detail::crc32(bytes.data(), bytes.size());
  bytes.append(reinterpret_cast<const char*>(&crc), sizeof crc);
  return bytes;
}

/**
 * Writes a checkpoint atomically.
 * @throws IoError if the file cannot be written.
 */
template <class S>
void saveMetaCheckpoint(const std::filesystem::path& path, const MetaCheckpoint<S>& c) {
  writeFileAtomically(path, encodeMetaCheckpoint(c));
}

/**
 * Reads a checkpoint written by saveMetaCheckpoint<S>().
 * @throws IoError if the file cannot be read; FormatError if it is not a checkpoint, of another
 *         format version, truncated, corrupted (checksum), inconsistent, or of another scalar type.
 */
template <class S>
MetaCheckpoint<S> loadMetaCheckpoint(const std::filesystem::path& path);

/**
 * Parses the bytes of a checkpoint file; `name` names them in messages (a file, or the file
 * that embeds them).  The errors of loadMetaCheckpoint().
 */
template <class S>
MetaCheckpoint<S> decodeMetaCheckpoint(std::string_view bytes, const std::string& name) {
  const std::string where = "metapref::loadMetaCheckpoint(`" + name + "`)";
  constexpr std::size_t header = 8 + sizeof(std::uint32_t) + sizeof(std::uint64_t);
  if (bytes.size() < 8 || std::memcmp(bytes.data(), detail::metaCheckpointMagic, 8) != 0)
    detail::fail<FormatError>(where, "not a metapref meta-learning checkpoint (bad magic)", "\"MPMETACK\"",
                              bytes.size() < 8 ? std::string("a file of ") + std::to_string(bytes.size()) + " bytes"
                                               : "\"" + detail::escapedBytes(std::string_view(bytes).substr(0, 8)) + "\"");
  if (bytes.size() < header)
    detail::fail<FormatError>(where, "file truncated (header)", std::to_string(header) + " bytes at least",
                              bytes.size());
  std::uint32_t version;
  std::memcpy(&version, bytes.data() + 8, sizeof version);
  if (version < metaCheckpointOldestVersion || version > metaCheckpointVersion)
    detail::fail<FormatError>(where, "unsupported checkpoint format version",
                              std::to_string(metaCheckpointOldestVersion) + ".." + std::to_string(metaCheckpointVersion),
                              version);
  std::uint64_t total;
  std::memcpy(&total, bytes.data() + 12, sizeof total);
  if (bytes.size() < total)
    detail::fail<FormatError>(where, "file truncated", std::to_string(total) + " bytes", bytes.size());
  if (bytes.size() > total)
    detail::fail<FormatError>(where, "trailing bytes after the checkpoint", std::to_string(total) + " bytes",
                              bytes.size());
  BinaryReader r(bytes, name);
  r.verifyTrailingChecksum();
  (void)r.get<std::uint64_t>();  // magic
  (void)r.get<std::uint32_t>();  // version
  (void)r.get<std::uint64_t>();  // size
  MetaCheckpoint<S> c;
  auto& a = c.architecture;
  if (version >= 2) c.taskFamily = r.getString(256);
  a.scalar = r.getString(64);
  const auto scalarSize = r.get<std::uint32_t>();
  if (a.scalar != detail::scalarName<S>() || scalarSize != sizeof(S))
    detail::fail<FormatError>(where, "other architecture: scalar type", detail::scalarName<S>(), a.scalar);
  const auto n = r.get<std::uint32_t>();
  if (n < 2 || n > 1024) detail::fail<FormatError>(where, "number of layer sizes", "2..1024", n);
  a.sizes.resize(n);
  r.getArray(a.sizes.data(), n);
  a.hidden = r.getString(256);
  a.hiddenSlope = r.get<double>();
  a.output = r.getString(256);
  a.outputSlope = r.get<double>();
  a.members = r.get<std::int64_t>();
  a.likelihood = r.getString(256);
  c.learner = r.getString(256);
  c.innerLr = r.getString(256);
  c.positiveRates = r.get<std::uint8_t>() != 0;
  c.innerSteps = r.get<std::int32_t>();
  c.outerSteps = r.get<std::int64_t>();
  if (c.innerSteps < 1) detail::fail<FormatError>(where, "inner steps", ">= 1", c.innerSteps);
  const auto readVector = [&](const char* what, typename MetaCheckpoint<S>::Vector& v) {
    const auto len = r.get<std::int64_t>();
    if (len < 0 || static_cast<std::uint64_t>(len) > r.remaining() / sizeof(S))
      detail::fail<FormatError>(where, std::string("length of ") + what, "<= " + std::to_string(r.remaining() / sizeof(S)),
                                len);
    v.resize(len);
    r.getArray(v.data(), static_cast<std::size_t>(len));
    detail::checkFinite(where, what, v);
  };
  try {
    readVector("theta", c.theta);
    readVector("rates", c.rates);
  } catch (const NonFiniteError& e) {
    detail::fail<FormatError>(where, std::string("non-finite values: ") + e.what());
  }
  detail::loadAdamState(r, c.optimizer, c.theta.size() + c.rates.size());
  r.expectEnd();
  return c;
}

template <class S>
MetaCheckpoint<S> loadMetaCheckpoint(const std::filesystem::path& path) {
  const std::string bytes = readFile(path);
  return decodeMetaCheckpoint<S>(bytes, path.string());
}

}  // namespace metapref

#endif
