#include "trocar/log_types.hpp"

#include <array>

#include "trocar/log_reader.hpp"
#include "trocar/service/decode_guard.hpp"

namespace trocar::log {
namespace {

struct TypeEntry {
  const char* name;
  int64_t hash;
};

template <std::size_t... I>
std::array<TypeEntry, kNumTypes> make_table(std::index_sequence<I...>) {
  return {TypeEntry{std::tuple_element_t<I, TypeList>::getTypeName(), std::tuple_element_t<I, TypeList>::getHash()}...};
}

const std::array<TypeEntry, kNumTypes>& table() {
  static const std::array<TypeEntry, kNumTypes> entries = make_table(std::make_index_sequence<kNumTypes>{});
  return entries;
}

}  // namespace

const char* type_name(TypeId id) {
  if (id < 0 || id >= kNumTypes) return "unknown";
  return table()[static_cast<std::size_t>(id)].name;
}

int64_t type_hash(TypeId id) { return id < 0 || id >= kNumTypes ? 0 : table()[static_cast<std::size_t>(id)].hash; }

TypeId find_type(const uint8_t* data, std::size_t size) {
  if (size < 8) return kUnknownType;
  const auto hash = static_cast<int64_t>(read_be64(data));
  const auto& entries = table();
  for (std::size_t i = 0; i < entries.size(); ++i) {
    if (entries[i].hash == hash) return static_cast<TypeId>(i);
  }
  return kUnknownType;
}

const char* to_string(DecodeError e) {
  switch (e) {
    case DecodeError::kNone: return "none";
    case DecodeError::kBadLength: return "bad_length";
    case DecodeError::kUndecodable: return "undecodable";
    case DecodeError::kException: return "decode_exception";
  }
  return "none";
}

std::string detail::guard_check(TypeId id, const uint8_t* data, std::size_t size) {
  std::string reason;
  with_type(id, [&]<typename T>(std::type_identity<T>) {
    const service::Verdict v = service::DecodeGuard<T>::check(data, size);
    if (!v.ok()) reason = v.what();
  });
  return reason;
}

}  // namespace trocar::log
