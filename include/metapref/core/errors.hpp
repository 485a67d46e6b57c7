/**
 * @file core/errors.hpp
 * @brief The metapref exception hierarchy.  MIT License.
 *
 * Every error thrown by metapref derives from metapref::Error, so callers can catch the whole
 * library with one handler, and also from the standard exception that fits:
 *
 *   Error
 *   |- InvalidArgument   (std::invalid_argument)  bad caller input
 *   |  |- DimensionError                           a size or shape does not match
 *   |  |- NonFiniteError                           a NaN or infinity where a finite value is needed
 *   |- IoError           (std::runtime_error)      a file could not be opened, read or written
 *   |  |- FormatError                              a file is truncated, corrupted, of another version
 *   |                                              or of another architecture
 *   |- NumericalError    (std::runtime_error)      a computation failed (divergence, overflow)
 *
 * Messages follow one pattern: "metapref::Class::method(): what, expected X, got Y".
 */
#ifndef METAPREF_CORE_ERRORS_HPP
#define METAPREF_CORE_ERRORS_HPP

#include <stdexcept>
#include <string>

namespace metapref {

//! Tag base of every metapref exception (catch `const metapref::Error&`).
class Error {
 public:
  virtual ~Error() = default;
  //! The message, as std::exception::what() returns it.
  virtual const char* message() const noexcept = 0;
};

//! Bad caller input.
class InvalidArgument : public std::invalid_argument, public Error {
 public:
  explicit InvalidArgument(const std::string& what) : std::invalid_argument(what) {}
  const char* message() const noexcept override { return what(); }
};

//! A size or shape does not match what the call needs.
class DimensionError : public InvalidArgument {
 public:
  using InvalidArgument::InvalidArgument;
};

//! A NaN or an infinity where a finite value is needed.
class NonFiniteError : public InvalidArgument {
 public:
  using InvalidArgument::InvalidArgument;
};

//! A file could not be opened, read or written.
class IoError : public std::runtime_error, public Error {
 public:
  explicit IoError(const std::string& what) : std::runtime_error(what) {}
  const char* message() const noexcept override { return what(); }
};

//! A file's content is damaged or does not match (magic, version, shapes, checksum).
class FormatError : public IoError {
 public:
  using IoError::IoError;
};

//! A numerical computation failed.
class NumericalError : public std::runtime_error, public Error {
 public:
  explicit NumericalError(const std::string& what) : std::runtime_error(what) {}
  const char* message() const noexcept override { return what(); }
};

}  // namespace metapref

#endif
