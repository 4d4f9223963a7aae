#pragma once

#include <iosfwd>
#include <map>
#include <string>

#include "trocar/kinematics.hpp"

namespace trocar {

//! `trocar query`: answers one JSON request line with one JSON line (SI units); see docs/query.md.
class QueryProcessor {
 public:
  //! Answers one request; a request that is not valid gets {"error": "..."} naming what is wrong.
  std::string handle(const std::string& line);
  //! Answers every line of `in` on `out` until end of input; returns the number of error replies.
  int run(std::istream& in, std::ostream& out);

 private:
  const Kinematics& arm(const std::string& path);
  std::map<std::string, Kinematics> arms_;  //!< arm models by path, loaded once
};

}  // namespace trocar
