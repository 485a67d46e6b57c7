// Tests of the core layer: version macros against project(VERSION), atomic and durable file
// writes, the checked binary reader/writer and its CRC-32, the seeded random helpers, the
// deterministic parallelFor, the exception hierarchy and the message format of the checks.

#include <catch2/catch.hpp>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <mutex>
#include <numeric>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

#include <metapref/core.hpp>
#include <metapref/version.hpp>

using namespace metapref;
using Catch::Matchers::Contains;
using Catch::Matchers::StartsWith;

namespace {

// Matches an exception whose what() contains a text.
class MessageContains : public Catch::MatcherBase<std::exception> {
 public:
  explicit MessageContains(std::string text) : text_(std::move(text)) {}
  bool match(const std::exception& e) const override { return std::string(e.what()).find(text_) != std::string::npos; }
  std::string describe() const override { return "has a message containing \"" + text_ + "\""; }

 private:
  std::string text_;
};

}  // namespace

// Checks the exception type and that its message contains `text`, evaluating `expr` once.
#define CHECK_THROWS_AS_WITH(expr, Type, text) CHECK_THROWS_MATCHES(expr, Type, MessageContains(text))

namespace {

namespace fs = std::filesystem;

// A fresh, empty folder under the system temp dir, removed with everything in it at scope exit.
class TempDir {
 public:
  TempDir() {
    std::string tmpl = (fs::temp_directory_path() / "metapref_test_core.XXXXXX").string();
    if (::mkdtemp(tmpl.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    path_ = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const fs::path& path() const { return path_; }
  // Names of every entry of the folder, sorted.
  std::vector<std::string> entries() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(path_)) names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    return names;
  }

 private:
  fs::path path_;
};

std::uint32_t crcOf(std::string_view s) { return detail::crc32(s.data(), s.size()); }

}  // namespace

// ---------------------------------------------------------------------------------------------
// Version

TEST_CASE("Version: the macros and version() agree with project(VERSION)", "[core][version]") {
  const std::string expected = METAPREF_EXPECTED_VERSION;
  CHECK(std::string(METAPREF_VERSION_STRING) == expected);
  CHECK(std::string(version()) == expected);
  const std::string fromParts = std::to_string(METAPREF_VERSION_MAJOR) + "." + std::to_string(METAPREF_VERSION_MINOR) +
                                "." + std::to_string(METAPREF_VERSION_PATCH);
  CHECK(fromParts == expected);
  static_assert(version()[0] != '\0', "metapref::version() is usable in constant expressions");
}

// ---------------------------------------------------------------------------------------------
// Files

TEST_CASE("writeFileAtomically: writes the exact bytes, overwrites, and leaves no temporary file",
          "[core][file]") {
  TempDir dir;
  const fs::path file = dir.path() / "data.bin";
  std::string bytes = "line one\nline two\n";
  bytes.push_back('\0');
  bytes += "\xff\x01 after a NUL";
  writeFileAtomically(file, bytes);
  CHECK(readFile(file) == bytes);
  CHECK(dir.entries() == std::vector<std::string>{"data.bin"});

  SECTION("overwrite with shorter content") {
    writeFileAtomically(file, "short");
    CHECK(readFile(file) == "short");
    CHECK(fs::file_size(file) == 5);
    CHECK(dir.entries() == std::vector<std::string>{"data.bin"});
  }
  SECTION("overwrite with empty content") {
    writeFileAtomically(file, "");
    CHECK(readFile(file).empty());
    CHECK(dir.entries() == std::vector<std::string>{"data.bin"});
  }
  SECTION("a large write") {
    std::string big(3'000'000, 'x');
    for (std::size_t i = 0; i < big.size(); i += 997) big[i] = static_cast<char>(i % 251);
    writeFileAtomically(file, big);
    CHECK(readFile(file) == big);
    CHECK(dir.entries() == std::vector<std::string>{"data.bin"});
  }
}

TEST_CASE("writeFileAtomically: a missing folder throws IoError naming the path", "[core][file]") {
  TempDir dir;
  const fs::path file = dir.path() / "no_such_folder" / "out.txt";
  CHECK_THROWS_AS_WITH(writeFileAtomically(file, "x"), IoError, (dir.path() / "no_such_folder").string());
  CHECK_THROWS_WITH(writeFileAtomically(file, "x"), StartsWith("metapref::writeFileAtomically(): "));
  CHECK_FALSE(fs::exists(file));
  CHECK(dir.entries().empty());
}

TEST_CASE("removeStaleTemporaries: removes a killed writer's temporaries, keeps one being written",
          "[core][file]") {
  TempDir dir;
  const fs::path target = dir.path() / "checkpoint.bin";
  writeFileAtomically(target, "the real one");
  for (const char* name : {".checkpoint.bin.tmp.aaaaaa", ".checkpoint.bin.tmp.bbbbbb", ".other.bin.tmp.cccccc",
                           ".checkpoint.bin.tmp.toolong7"})
    writeFileAtomically(dir.path() / name, "stale");
  // A writer that is alive: it holds the lock on its temporary (as writeFileAtomically does).
  const fs::path live = dir.path() / ".checkpoint.bin.tmp.bbbbbb";
  const int fd = ::open(live.c_str(), O_RDONLY);
  REQUIRE(fd >= 0);
  REQUIRE(::flock(fd, LOCK_EX) == 0);
  CHECK(removeStaleTemporaries(target) == 1);
  CHECK(!fs::exists(dir.path() / ".checkpoint.bin.tmp.aaaaaa"));
  CHECK(fs::exists(live));
  CHECK(fs::exists(dir.path() / ".other.bin.tmp.cccccc"));     // another file's
  CHECK(fs::exists(dir.path() / ".checkpoint.bin.tmp.toolong7"));  // not a mkstemp name
  CHECK(readFile(target) == "the real one");
  ::close(fd);  // the writer died: its lock is gone
  CHECK(removeStaleTemporaries(target) == 1);
  CHECK(!fs::exists(live));
  CHECK(removeStaleTemporaries(dir.path() / "nowhere" / "x.bin") == 0);
}

TEST_CASE("readFile: a missing file throws IoError naming the path and an empty file reads empty", "[core][file]") {
  TempDir dir;
  const fs::path missing = dir.path() / "missing.txt";
  CHECK_THROWS_AS_WITH(readFile(missing), IoError, missing.string());
  CHECK_THROWS_WITH(readFile(missing), StartsWith("metapref::readFile(): cannot open"));
  writeFileAtomically(dir.path() / "empty", "");
  CHECK(readFile(dir.path() / "empty").empty());
}

TEST_CASE("appendLineDurably: appends whole lines, adding the newline only when missing", "[core][file]") {
  TempDir dir;
  const fs::path log = dir.path() / "log.jsonl";
  appendLineDurably(log, "{\"a\":1}");
  appendLineDurably(log, "{\"b\":2}\n");
  appendLineDurably(log, "");
  CHECK(readFile(log) == "{\"a\":1}\n{\"b\":2}\n\n");
  CHECK_THROWS_AS_WITH(appendLineDurably(dir.path() / "nope" / "log", "x"), IoError, "metapref::appendLineDurably()");
  CHECK_THROWS_WITH(appendLineDurably(dir.path() / "nope" / "log", "x"), Contains((dir.path() / "nope").string()));
}

// ---------------------------------------------------------------------------------------------
// CRC-32 and the binary reader/writer

TEST_CASE("crc32: the standard check value and incremental use", "[core][file]") {
  CHECK(crcOf("123456789") == 0xCBF43926u);
  CHECK(crcOf("") == 0u);
  CHECK(crcOf("The quick brown fox jumps over the lazy dog") == 0x414FA339u);
  const std::string a = "hello, ", b = "world";
  CHECK(detail::crc32(b.data(), b.size(), crcOf(a)) == crcOf(a + b));
}

TEST_CASE("sha256: the FIPS 180-4 example digests, incremental use, and content identity", "[core][sha256]") {
  CHECK(sha256Hex("") == "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  CHECK(sha256Hex("abc") == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  CHECK(sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq") ==
        "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  const std::string million(1000000, 'a');
  CHECK(sha256Hex(million) == "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  // Incremental updates in odd pieces (crossing the 64-byte blocks) give the one-shot digest;
  // lengths 55, 56 and 64 exercise the padding's block boundary.
  Sha256 inc;
  for (std::size_t at = 0; at < million.size();) {
    const std::size_t n = std::min<std::size_t>(1 + at % 97, million.size() - at);
    inc.update(million.data() + at, n);
    at += n;
  }
  CHECK(inc.hex() == sha256Hex(million));
  for (std::size_t n : {55u, 56u, 63u, 64u, 65u}) {
    const std::string s(n, 'x');
    Sha256 a;
    a.update(s.substr(0, n / 2));
    a.update(s.substr(n / 2));
    CHECK(a.hex() == sha256Hex(s));
  }
  // Two files that end in the CRC-32 of their own bytes have the same CRC-32 over the whole
  // file (the residue), whatever their content; their SHA-256 digests differ.
  auto withCrc = [](std::string body) {
    const std::uint32_t c = crcOf(body);
    for (int i = 0; i < 4; ++i) body.push_back(static_cast<char>((c >> (8 * i)) & 0xFFu));
    return body;
  };
  const std::string f1 = withCrc("checkpoint one"), f2 = withCrc("another checkpoint, longer");
  CHECK(crcOf(f1) == crcOf(f2));
  CHECK(sha256Hex(f1) != sha256Hex(f2));
}

namespace {

std::string sampleFile() {
  BinaryWriter w;
  w.put<std::uint32_t>(0x4D505246u);
  w.put<std::int64_t>(-123456789012345);
  w.put<double>(3.25);
  w.put<float>(-0.5f);
  const std::vector<float> xs = {1.0f, 2.5f, -3.0f, std::numeric_limits<float>::max()};
  w.putArray(xs.data(), xs.size());
  w.putString("ensemble");
  w.putString("");
  w.putChecksum();
  return w.bytes();
}

}  // namespace

TEST_CASE("BinaryWriter/BinaryReader: round trip of values, arrays and strings", "[core][file]") {
  const std::string bytes = sampleFile();
  CHECK(bytes.size() == 4 + 8 + 8 + 4 + 16 + (4 + 8) + 4 + 4);
  BinaryReader r(bytes, "sample.bin");
  r.verifyTrailingChecksum();
  CHECK(r.get<std::uint32_t>() == 0x4D505246u);
  CHECK(r.get<std::int64_t>() == -123456789012345);
  CHECK(r.get<double>() == 3.25);
  CHECK(r.get<float>() == -0.5f);
  std::vector<float> xs(4);
  r.getArray(xs.data(), xs.size());
  CHECK(xs == std::vector<float>{1.0f, 2.5f, -3.0f, std::numeric_limits<float>::max()});
  CHECK(r.getString() == "ensemble");
  CHECK(r.getString().empty());
  CHECK(r.remaining() == 0);
  CHECK_NOTHROW(r.expectEnd());
  // Little-endian on disk: the first byte is the low byte of the magic.
  CHECK(static_cast<unsigned char>(bytes[0]) == 0x46);
}

TEST_CASE("BinaryReader: every truncation is a FormatError naming the file", "[core][file]") {
  const std::string bytes = sampleFile();
  const std::string body = bytes.substr(0, bytes.size() - 4);  // without the checksum
  for (std::size_t cut = 0; cut < body.size(); ++cut) {
    INFO("file cut to " << cut << " bytes");
    BinaryReader r(std::string_view(body).substr(0, cut), "cut.bin");
    auto readAll = [&r] {
      r.get<std::uint32_t>();
      r.get<std::int64_t>();
      r.get<double>();
      r.get<float>();
      std::vector<float> xs(4);
      r.getArray(xs.data(), xs.size());
      r.getString();
      r.getString();
    };
    CHECK_THROWS_AS_WITH(readAll(), FormatError, "metapref::BinaryReader(`cut.bin`): file truncated at byte");
  }
  SECTION("a checked file shorter than its checksum") {
    BinaryReader r(std::string_view(bytes).substr(0, 3), "tiny.bin");
    CHECK_THROWS_AS_WITH(r.verifyTrailingChecksum(), FormatError, "tiny.bin");
  }
  SECTION("an array length that would overflow") {
    BinaryReader r(body, "big.bin");
    std::vector<double> out(1);
    CHECK_THROWS_AS(r.getArray(out.data(), std::numeric_limits<std::size_t>::max() / 4), FormatError);
  }
  SECTION("a string longer than its limit") {
    BinaryReader r(std::string_view(body).substr(40), "str.bin");  // at the "ensemble" string
    CHECK_THROWS_AS_WITH(r.getString(4), FormatError, "string length, expected <= 4, got 8");
  }
}

TEST_CASE("BinaryReader: a flipped bit anywhere fails the checksum", "[core][file]") {
  const std::string bytes = sampleFile();
  for (std::size_t i = 0; i < bytes.size(); ++i)
    for (int bit = 0; bit < 8; bit += 3) {
      std::string damaged = bytes;
      damaged[i] = static_cast<char>(damaged[i] ^ (1 << bit));
      BinaryReader r(damaged, "damaged.bin");
      INFO("byte " << i << " bit " << bit);
      CHECK_THROWS_AS_WITH(r.verifyTrailingChecksum(), FormatError,
                           "metapref::BinaryReader(`damaged.bin`): checksum mismatch");
    }
}

TEST_CASE("BinaryReader: expectEnd reports trailing bytes", "[core][file]") {
  BinaryWriter w;
  w.put<std::uint16_t>(7);
  w.put<std::uint8_t>(1);
  BinaryReader r(w.bytes(), "trail.bin");
  CHECK(r.get<std::uint16_t>() == 7);
  CHECK_THROWS_AS_WITH(r.expectEnd(), FormatError, "trailing bytes, expected 0, got 1");
  r.get<std::uint8_t>();
  CHECK_NOTHROW(r.expectEnd());
}

TEST_CASE("Files: a checked file survives a disk round trip", "[core][file]") {
  TempDir dir;
  writeFileAtomically(dir.path() / "model.bin", sampleFile());
  const std::string back = readFile(dir.path() / "model.bin");
  BinaryReader r(back, "model.bin");
  CHECK_NOTHROW(r.verifyTrailingChecksum());
  CHECK(r.get<std::uint32_t>() == 0x4D505246u);
}

// ---------------------------------------------------------------------------------------------
// Random helpers

TEST_CASE("Rng: is the standard mt19937_64", "[core][random]") {
  static_assert(std::is_same_v<Rng, std::mt19937_64>);
  Rng rng;  // default seed 5489: the standard fixes the 10000th output
  rng.discard(9999);
  CHECK(rng() == 9981545732273789042ull);
}

TEST_CASE("Random: same seed gives the same sequence, another seed another one", "[core][random]") {
  auto draw = [](std::uint64_t seed) {
    Rng rng(seed);
    std::vector<double> v;
    for (int i = 0; i < 50; ++i) {
      v.push_back(uniform01(rng));
      v.push_back(normal(rng));
      v.push_back(static_cast<double>(uniformIndex(rng, 1000)));
      v.push_back(uniform(rng, -2.0, 3.0));
    }
    return v;
  };
  CHECK(draw(11) == draw(11));
  CHECK(draw(11) != draw(12));
}

TEST_CASE("Random: uniform01 and uniform stay in their half-open ranges", "[core][random]") {
  Rng rng(3);
  double lo = 1.0, hi = 0.0, sum = 0.0;
  const int n = 100000;
  for (int i = 0; i < n; ++i) {
    const double u = uniform01(rng);
    REQUIRE(u >= 0.0);
    REQUIRE(u < 1.0);
    lo = std::min(lo, u);
    hi = std::max(hi, u);
    sum += u;
    const double x = uniform(rng, -2.0, 3.0);
    REQUIRE(x >= -2.0);
    REQUIRE(x < 3.0);
  }
  CHECK(lo < 1e-3);
  CHECK(hi > 1.0 - 1e-3);
  CHECK(sum / n == Approx(0.5).margin(0.005));  // sd of the mean: 0.29 / sqrt(n) = 0.0009
}

TEST_CASE("Random: uniformIndex stays below n and is roughly uniform", "[core][random]") {
  Rng rng(5);
  for (std::uint64_t n : {std::uint64_t{1}, std::uint64_t{2}, std::uint64_t{3}, std::uint64_t{7},
                          std::uint64_t{1000}, (std::uint64_t{1} << 63) + 1, std::numeric_limits<std::uint64_t>::max()})
    for (int i = 0; i < 1000; ++i) REQUIRE(uniformIndex(rng, n) < n);
  // 10 bins, 100000 draws: each count is 10000 +- 95 (one sd); allow 5 sd.
  std::vector<int> counts(10, 0);
  for (int i = 0; i < 100000; ++i) ++counts[uniformIndex(rng, 10)];
  for (int c : counts) CHECK(std::abs(c - 10000) < 475);
  // Both halves of a range larger than 2^63 are reached (no modulo folding).
  const std::uint64_t big = (std::uint64_t{1} << 63) + (std::uint64_t{1} << 62);
  int upper = 0;
  for (int i = 0; i < 10000; ++i) upper += uniformIndex(rng, big) >= big / 2;
  CHECK(std::abs(upper - 5000) < 250);  // sd 50
}

TEST_CASE("Random: normal has mean 0 and variance 1", "[core][random]") {
  Rng rng(2022);
  const int n = 200000;
  double sum = 0.0, sq = 0.0;
  int beyond2 = 0;
  for (int i = 0; i < n; ++i) {
    const double x = normal(rng);
    REQUIRE(std::isfinite(x));
    sum += x;
    sq += x * x;
    beyond2 += std::abs(x) > 2.0;
  }
  const double mean = sum / n, var = sq / n - mean * mean;
  CHECK(std::abs(mean) < 0.011);        // sd of the mean: 1 / sqrt(n) = 0.0022; 5 sd
  CHECK(std::abs(var - 1.0) < 0.016);   // sd of the variance: sqrt(2 / n) = 0.0032; 5 sd
  CHECK(beyond2 / double(n) == Approx(0.0455).margin(0.0025));  // P(|Z| > 2) = 0.0455, sd 0.0005
}

TEST_CASE("Random: shuffle is a permutation, seeded, and moves every element everywhere", "[core][random]") {
  Rng rng(9);
  std::vector<int> v(100);
  std::iota(v.begin(), v.end(), 0);
  shuffle(v.begin(), v.end(), rng);
  std::vector<int> sorted = v;
  std::sort(sorted.begin(), sorted.end());
  std::vector<int> id(100);
  std::iota(id.begin(), id.end(), 0);
  CHECK(sorted == id);
  CHECK(v != id);

  std::vector<int> a = id, b = id;
  Rng r1(4), r2(4);
  shuffle(a.begin(), a.end(), r1);
  shuffle(b.begin(), b.end(), r2);
  CHECK(a == b);

  std::vector<int> empty, one = {42};
  shuffle(empty.begin(), empty.end(), rng);
  shuffle(one.begin(), one.end(), rng);
  CHECK(one == std::vector<int>{42});

  // Element 0 of a 5-element vector lands in each position with probability 1/5.
  std::vector<int> where(5, 0);
  for (int t = 0; t < 20000; ++t) {
    std::vector<int> w = {0, 1, 2, 3, 4};
    shuffle(w.begin(), w.end(), rng);
    ++where[static_cast<std::size_t>(std::find(w.begin(), w.end(), 0) - w.begin())];
  }
  for (int c : where) CHECK(std::abs(c - 4000) < 300);  // sd 57
}

// ---------------------------------------------------------------------------------------------
// parallelFor

TEST_CASE("parallelFor: runs every item exactly once on the requested threads", "[core][parallel]") {
  for (int threads : {1, 2, 4, 8})
    for (int items : {0, 1, 3, 4, 100}) {
      INFO(threads << " threads, " << items << " items");
      std::vector<std::atomic<int>> seen(static_cast<std::size_t>(items));
      for (auto& s : seen) s = 0;
      std::mutex m;
      std::set<std::thread::id> ids;
      parallelFor(items, threads, [&](int i) {
        seen[static_cast<std::size_t>(i)]++;
        std::lock_guard<std::mutex> lock(m);
        ids.insert(std::this_thread::get_id());
      });
      for (auto& s : seen) CHECK(s == 1);
      CHECK(static_cast<int>(ids.size()) == std::min(threads, items));
    }
}

TEST_CASE("parallelFor: an exception in any item reaches the caller", "[core][parallel]") {
  for (int threads : {1, 2, 4}) {
    INFO(threads << " threads");
    std::atomic<int> ran{0};
    CHECK_THROWS_AS_WITH(parallelFor(16, threads,
                                     [&](int i) {
                                       ++ran;
                                       if (i == 6) throw NumericalError("item 6 diverged");
                                     }),
                         NumericalError, "item 6 diverged");
    CHECK(ran >= 1);
  }
}

TEST_CASE("parallelFor: per-item outputs reduced in item order are bit-identical for 1, 2 and 4 threads",
          "[core][parallel]") {
  auto run = [](int threads) {
    const int items = 37;
    std::vector<double> partial(items);
    parallelFor(items, threads, [&](int i) {
      Rng rng(static_cast<std::uint64_t>(1000 + i));
      double s = 0.0;
      for (int k = 0; k < 1000; ++k) s += normal(rng) * 1e-3 + std::sin(k * 0.1 + i);
      partial[static_cast<std::size_t>(i)] = s;
    });
    double total = 0.0;
    for (double p : partial) total += p;
    return std::pair(partial, total);
  };
  const auto one = run(1);
  for (int threads : {2, 4}) {
    const auto other = run(threads);
    CHECK(other.first == one.first);
    CHECK(std::memcmp(&other.second, &one.second, sizeof(double)) == 0);
  }
}

TEST_CASE("parallelFor: forks reuse the same worker threads", "[core][parallel]") {
  // The pool's workers persist: repeated forks run on one fixed set of threads.
  std::mutex m;
  std::set<std::thread::id> ids;
  long sum = 0;
  for (int round = 0; round < 2000; ++round) {
    std::array<long, 2> part{};
    parallelFor(2, 2, [&](int i) {
      part[static_cast<std::size_t>(i)] = round + i;
      if (round % 100 == 0) {
        std::lock_guard<std::mutex> lock(m);
        ids.insert(std::this_thread::get_id());
      }
    });
    sum += part[0] + part[1];
  }
  CHECK(sum == 2L * (1999L * 2000L / 2) + 2000L);
  CHECK(ids.size() == 2);  // the caller and one persistent worker
}

TEST_CASE("parallelFor: nested forks and concurrent callers run every item once", "[core][parallel]") {
  std::vector<std::atomic<int>> seen(64);
  for (auto& s : seen) s = 0;
  auto nested = [&](int base) {
    parallelFor(4, 2, [&](int i) {
      parallelFor(4, 2, [&](int j) { seen[static_cast<std::size_t>(base + 4 * i + j)]++; });
    });
  };
  std::thread other([&] {
    for (int r = 0; r < 50; ++r) nested(32);
  });
  for (int r = 0; r < 50; ++r) nested(0);
  other.join();
  for (std::size_t k = 0; k < 16; ++k) CHECK(seen[k] == 50);
  for (std::size_t k = 32; k < 48; ++k) CHECK(seen[k] == 50);
  for (std::size_t k : {16u, 31u, 48u, 63u}) CHECK(seen[k] == 0);
}

// ---------------------------------------------------------------------------------------------
// Errors and checks

TEST_CASE("Errors: every exception is a metapref::Error and the right standard exception", "[core][errors]") {
  static_assert(std::is_base_of_v<Error, InvalidArgument> && std::is_base_of_v<std::invalid_argument, InvalidArgument>);
  static_assert(std::is_base_of_v<InvalidArgument, DimensionError>);
  static_assert(std::is_base_of_v<InvalidArgument, NonFiniteError>);
  static_assert(std::is_base_of_v<Error, IoError> && std::is_base_of_v<std::runtime_error, IoError>);
  static_assert(std::is_base_of_v<IoError, FormatError>);
  static_assert(std::is_base_of_v<Error, NumericalError> && std::is_base_of_v<std::runtime_error, NumericalError>);
  static_assert(!std::is_base_of_v<std::invalid_argument, IoError>);
  static_assert(!std::is_base_of_v<IoError, NumericalError>);

  auto asError = [](auto thrower) -> std::string {
    try {
      thrower();
    } catch (const Error& e) {
      return e.message();
    }
    return "not thrown";
  };
  CHECK(asError([] { throw InvalidArgument("ia"); }) == "ia");
  CHECK(asError([] { throw DimensionError("dim"); }) == "dim");
  CHECK(asError([] { throw NonFiniteError("nan"); }) == "nan");
  CHECK(asError([] { throw IoError("io"); }) == "io");
  CHECK(asError([] { throw FormatError("fmt"); }) == "fmt");
  CHECK(asError([] { throw NumericalError("num"); }) == "num");

  CHECK_THROWS_AS(throw DimensionError("x"), std::invalid_argument);
  CHECK_THROWS_AS(throw NonFiniteError("x"), std::logic_error);
  CHECK_THROWS_AS(throw FormatError("x"), std::runtime_error);
  CHECK_THROWS_AS(throw FormatError("x"), IoError);
  CHECK_THROWS_AS(throw NumericalError("x"), std::runtime_error);
  CHECK_THROWS_WITH(throw FormatError("what text"), "what text");
}

TEST_CASE("Checks: messages read where: what - expected X - got Y", "[core][errors]") {
  constexpr std::string_view where = "metapref::Thing::method()";
  CHECK_THROWS_AS(detail::fail(where, "rows of `X`", 3, 4), InvalidArgument);
  CHECK_THROWS_WITH(detail::fail(where, "rows of `X`", 3, 4), "metapref::Thing::method(): rows of `X`, expected 3, got 4");
  CHECK_THROWS_AS(detail::fail<NumericalError>(where, "loss", "finite", "nan"), NumericalError);
  CHECK_THROWS_WITH(detail::fail<IoError>(where, "cannot open `f`"), "metapref::Thing::method(): cannot open `f`");
  CHECK_THROWS_AS(detail::fail<IoError>(where, "cannot open `f`"), IoError);

  CHECK_NOTHROW(detail::checkSize(where, "size of `v`", 5, 5));
  CHECK_THROWS_AS(detail::checkSize(where, "size of `v`", 5, 4), DimensionError);
  CHECK_THROWS_WITH(detail::checkSize(where, "size of `v`", 5, 4),
                    "metapref::Thing::method(): size of `v`, expected 5, got 4");

  CHECK_NOTHROW(detail::checkPositive(where, "pairs", 1));
  CHECK_THROWS_AS(detail::checkPositive(where, "pairs", 0), DimensionError);
  CHECK_THROWS_WITH(detail::checkPositive(where, "pairs", 0), "metapref::Thing::method(): pairs, expected > 0, got 0");

  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(3, 4);
  CHECK_NOTHROW(detail::checkFinite(where, "inputs", m));
  m(1, 2) = std::numeric_limits<double>::quiet_NaN();
  m(2, 3) = std::numeric_limits<double>::infinity();
  CHECK_THROWS_AS(detail::checkFinite(where, "inputs", m), NonFiniteError);
  CHECK_THROWS_WITH(detail::checkFinite(where, "inputs", m),
                    "metapref::Thing::method(): inputs, expected finite values, got nan at (1, 2)");
  m(1, 2) = 0.0;
  CHECK_THROWS_WITH(detail::checkFinite(where, "inputs", m.cast<float>()),
                    "metapref::Thing::method(): inputs, expected finite values, got inf at (2, 3)");

  CHECK_NOTHROW(detail::checkRange(where, "p", 0.0, 0.0, 1.0));
  CHECK_NOTHROW(detail::checkRange(where, "p", 1.0, 0.0, 1.0));
  CHECK_THROWS_AS(detail::checkRange(where, "p", 1.5, 0.0, 1.0), InvalidArgument);
  CHECK_THROWS_WITH(detail::checkRange(where, "p", 1.5, 0.0, 1.0),
                    "metapref::Thing::method(): p, expected a finite value in [0, 1], got 1.5");
  CHECK_THROWS_AS(detail::checkRange(where, "p", std::nan(""), 0.0, 1.0), InvalidArgument);
  CHECK_THROWS_AS(detail::checkRange(where, "p", -std::numeric_limits<double>::infinity(), -1e300, 1.0),
                  InvalidArgument);
}
