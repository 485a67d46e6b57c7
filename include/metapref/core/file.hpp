/**
 * @file core/file.hpp
 * @brief Atomic file writes, whole-file reads, CRC-32 and a checked binary reader/writer.
 *        MIT License.
 *
 * Every file metapref writes goes through writeFileAtomically(): the bytes go to a temporary file
 * in the same folder, which is fsync'ed and renamed over the target, and the folder is fsync'ed,
 * so a crash leaves either the old file or the new one, never a torn one.  The temporary file
 * `.<name>.tmp.XXXXXX` is locked (flock) by its writer until it is renamed, so that
 * removeStaleTemporaries() can remove the ones a killed writer left, and only those.
 *
 * Binary formats are little-endian; BinaryReader throws FormatError on any read past the end.
 */
#ifndef METAPREF_CORE_FILE_HPP
#define METAPREF_CORE_FILE_HPP

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <bit>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "metapref/core/check.hpp"
#include "metapref/core/errors.hpp"

static_assert(std::endian::native == std::endian::little,
              "metapref: the binary file formats assume a little-endian machine");

namespace metapref {

namespace detail {

//! CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320) of a byte range.
inline std::uint32_t crc32(const void* data, std::size_t n, std::uint32_t crc = 0) {
  static const std::array<std::uint32_t, 256> table = [] {
    std::array<std::uint32_t, 256> t{};
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  const auto* p = static_cast<const unsigned char*>(data);
  crc = ~crc;
  for (std::size_t i = 0; i < n; ++i) crc = table[(crc ^ p[i]) & 0xFFu] ^ (crc >> 8);
  return ~crc;
}

inline std::string errnoText() { return std::strerror(errno); }

}  // namespace detail

/**
 * Writes `bytes` to `path` atomically: temporary file, fsync, rename, fsync of the folder.
 * @throws IoError naming the path and the system error.
 */
inline void writeFileAtomically(const std::filesystem::path& path, std::string_view bytes) {
  constexpr std::string_view where = "metapref::writeFileAtomically()";
  const std::filesystem::path dir =
      path.has_parent_path() ? path.parent_path() : std::filesystem::path(".");
  std::string hidden(".");  // += rather than "." + s: g++ 12 reports a false -Wrestrict on the latter
  hidden += path.filename().string();
  hidden += ".tmp.XXXXXX";
  std::string tmpl = (dir / hidden).string();
  const int fd = ::mkstemp(tmpl.data());
  if (fd < 0) detail::fail<IoError>(where, "cannot create a temporary file in `" + dir.string() + "`: " + detail::errnoText());
  (void)::flock(fd, LOCK_EX);  // held until the rename: the file is not stale while we write it
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t w = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (w < 0) {
      if (errno == EINTR) continue;
      const std::string err = detail::errnoText();
      ::close(fd);
      ::unlink(tmpl.c_str());
      detail::fail<IoError>(where, "cannot write `" + tmpl + "`: " + err);
    }
    done += static_cast<std::size_t>(w);
  }
  if (::fchmod(fd, 0644) != 0 || ::fsync(fd) != 0) {
    const std::string err = detail::errnoText();
    ::close(fd);
    ::unlink(tmpl.c_str());
    detail::fail<IoError>(where, "cannot sync `" + tmpl + "`: " + err);
  }
  if (::rename(tmpl.c_str(), path.c_str()) != 0) {
    const std::string err = detail::errnoText();
    ::unlink(tmpl.c_str());
    ::close(fd);
    detail::fail<IoError>(where, "cannot rename onto `" + path.string() + "`: " + err);
  }
  ::close(fd);
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

/**
 * Removes the temporary files `.<name>.tmp.XXXXXX` of writeFileAtomically(path, ...) that a
 * killed writer left behind: only those whose lock no live process holds (a file being written
 * right now is kept).  Returns how many were removed.
 */
inline std::size_t removeStaleTemporaries(const std::filesystem::path& path) {
  namespace fs = std::filesystem;
  const fs::path dir = path.has_parent_path() ? path.parent_path() : fs::path(".");
  std::string prefix(".");
  prefix += path.filename().string();
  prefix += ".tmp.";
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return 0;
  std::vector<fs::path> candidates;
  for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name.size() == prefix.size() + 6 && name.compare(0, prefix.size(), prefix) == 0) candidates.push_back(e.path());
  }
  std::size_t removed = 0;
  for (const fs::path& p : candidates) {
    const int fd = ::open(p.c_str(), O_RDONLY | O_NOFOLLOW);
    if (fd < 0) continue;
    struct stat held{}, named{};
    if (::flock(fd, LOCK_EX | LOCK_NB) == 0 && ::fstat(fd, &held) == 0 && ::stat(p.c_str(), &named) == 0 &&
        held.st_dev == named.st_dev && held.st_ino == named.st_ino && ::unlink(p.c_str()) == 0)
      ++removed;
    ::close(fd);
  }
  return removed;
}

/**
 * Reads a whole file.
 * @throws IoError if it cannot be opened or read.
 */
inline std::string readFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) detail::fail<IoError>("metapref::readFile()", "cannot open `" + path.string() + "`");
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) detail::fail<IoError>("metapref::readFile()", "cannot read `" + path.string() + "`");
  return bytes;
}

/**
 * Appends one line to a text file and flushes it to the disk (fsync) before returning: used for
 * logs where nothing may be lost (metrics, human labels).
 */
inline void appendLineDurably(const std::filesystem::path& path, std::string_view line) {
  constexpr std::string_view where = "metapref::appendLineDurably()";
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  if (fd < 0) detail::fail<IoError>(where, "cannot open `" + path.string() + "`: " + detail::errnoText());
  std::string buf(line);
  if (buf.empty() || buf.back() != '\n') buf.push_back('\n');
  std::size_t done = 0;
  while (done < buf.size()) {
    const ssize_t w = ::write(fd, buf.data() + done, buf.size() - done);
    if (w < 0) {
      if (errno == EINTR) continue;
      const std::string err = detail::errnoText();
      ::close(fd);
      detail::fail<IoError>(where, "cannot append to `" + path.string() + "`: " + err);
    }
    done += static_cast<std::size_t>(w);
  }
  ::fsync(fd);
  ::close(fd);
}

//! Little-endian binary writer into a growing byte string.
class BinaryWriter {
 public:
  //! Appends a trivially copyable value.
  template <class T>
    requires std::is_trivially_copyable_v<T>
  void put(const T& v) {
    bytes_.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  //! Appends n values from p.
  template <class T>
    requires std::is_trivially_copyable_v<T>
  void putArray(const T* p, std::size_t n) {
    if (n == 0) return;
    bytes_.append(reinterpret_cast<const char*>(p), n * sizeof(T));
  }
  //! Appends a length-prefixed (u32) string.
  void putString(std::string_view s) {
    put<std::uint32_t>(static_cast<std::uint32_t>(s.size()));
    bytes_.append(s.data(), s.size());
  }
  //! Appends the CRC-32 of everything written so far.
  void putChecksum() { put<std::uint32_t>(detail::crc32(bytes_.data(), bytes_.size())); }
  //! The bytes written.
  const std::string& bytes() const { return bytes_; }

 private:
  std::string bytes_;
};

//! Little-endian binary reader; every read past the end throws FormatError naming the file.
class BinaryReader {
 public:
  //! @param bytes the whole file; @param name the file's name for messages.
  BinaryReader(std::string_view bytes, std::string name) : bytes_(bytes), name_(std::move(name)) {}

  //! Reads a trivially copyable value.
  template <class T>
    requires std::is_trivially_copyable_v<T>
  T get() {
    need(sizeof(T));
    T v;
    std::memcpy(&v, bytes_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  //! Reads n values into p.
  template <class T>
    requires std::is_trivially_copyable_v<T>
  void getArray(T* p, std::size_t n) {
    if (n == 0) return;
    if (n > (bytes_.size() - pos_) / sizeof(T)) truncated(n * sizeof(T));
    std::memcpy(p, bytes_.data() + pos_, n * sizeof(T));
    pos_ += n * sizeof(T);
  }
  //! Reads a length-prefixed string (at most maxLen bytes).
  std::string getString(std::size_t maxLen = 1u << 20) {
    const auto n = get<std::uint32_t>();
    if (n > maxLen) detail::fail<FormatError>(where(), "string length", "<= " + detail::str(maxLen), n);
    need(n);
    std::string s(bytes_.substr(pos_, n));
    pos_ += n;
    return s;
  }
  /**
   * Checks that the file ends in the CRC-32 of everything before it: call this first, on a fresh
   * reader, so that a damaged file is reported as such before any field is interpreted.
   */
  void verifyTrailingChecksum() {
    if (bytes_.size() < sizeof(std::uint32_t)) truncated(sizeof(std::uint32_t));
    const std::size_t body = bytes_.size() - sizeof(std::uint32_t);
    std::uint32_t stored;
    std::memcpy(&stored, bytes_.data() + body, sizeof stored);
    const std::uint32_t actual = detail::crc32(bytes_.data(), body);
    if (stored != actual)
      detail::fail<FormatError>(where(), "checksum mismatch (the file is damaged)",
                                detail::str(stored), detail::str(actual));
    bytes_ = bytes_.substr(0, body);
  }
  //! Bytes left unread.
  std::size_t remaining() const { return bytes_.size() - pos_; }
  //! Throws unless every byte was read.
  void expectEnd() const {
    if (remaining() != 0)
      detail::fail<FormatError>(where(), "trailing bytes", 0, remaining());
  }
  //! The location for messages: "metapref::BinaryReader(<file>)".
  std::string where() const { return "metapref::BinaryReader(`" + name_ + "`)"; }

 private:
  void need(std::size_t n) {
    if (n > bytes_.size() - pos_) truncated(n);
  }
  [[noreturn]] void truncated(std::size_t n) const {
    detail::fail<FormatError>(where(), "file truncated at byte " + detail::str(pos_),
                              detail::str(n) + " more bytes", detail::str(bytes_.size() - pos_));
  }
  std::string_view bytes_;
  std::string name_;
  std::size_t pos_ = 0;
};

/**
 * Writes obj (anything with save(BinaryWriter&)) to `path` atomically, followed by the CRC-32 of
 * its bytes.
 */
template <class T>
void saveWithChecksum(const T& obj, const std::filesystem::path& path) {
  BinaryWriter w;
  obj.save(w);
  w.putChecksum();
  writeFileAtomically(path, w.bytes());
}

/**
 * Reads into obj (anything with load(BinaryReader&)) a file written by saveWithChecksum(): the
 * checksum is verified before any field is read, and trailing bytes are an error.
 */
template <class T>
void loadWithChecksum(T& obj, const std::filesystem::path& path) {
  const std::string bytes = readFile(path);
  BinaryReader r(bytes, path.string());
  r.verifyTrailingChecksum();
  obj.load(r);
  r.expectEnd();
}

}  // namespace metapref

#endif
