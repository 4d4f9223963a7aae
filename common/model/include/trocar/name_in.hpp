#pragma once

// The one way trocar turns an enum value into its name. Apart from types.hpp (which pulls in
// Eigen) so that plain code, such as the bridge protocol's host view, can use it too.

#include <cstddef>

namespace trocar {

//! names[value] for an enum or integer whose values 0..N-1 index a table of names (in enum
//! order), "unknown" for any other value: the one way trocar turns a value into its name.
template <std::size_t N, typename E>
constexpr const char* name_in(const char* const (&names)[N], E value) {
  const auto index = static_cast<long long>(value);
  return index >= 0 && index < static_cast<long long>(N) ? names[index] : "unknown";
}

}  // namespace trocar
