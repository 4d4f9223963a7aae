#include "trocar/types.hpp"

#include <iterator>

namespace trocar {

const char* to_string(Status status) {
  static constexpr const char* kNames[] = {"ok", "invalid_input", "singular", "limit_reached",
                                           "not_converged"};  // enum order
  static_assert(std::size(kNames) == static_cast<std::size_t>(Status::kNotConverged) + 1);
  return name_in(kNames, status);
}

}  // namespace trocar
