/**
 * @file version.hpp
 * @brief Version of the metapref library.  MIT License.
 */
#ifndef METAPREF_VERSION_HPP
#define METAPREF_VERSION_HPP

#define METAPREF_VERSION_MAJOR 0
#define METAPREF_VERSION_MINOR 1
#define METAPREF_VERSION_PATCH 0
#define METAPREF_VERSION_STRING "0.1.0"

namespace metapref {

//! The library version as "MAJOR.MINOR.PATCH".
inline constexpr const char* version() noexcept { return METAPREF_VERSION_STRING; }

}  // namespace metapref

#endif
