#pragma once

// thrown_message(): error paths are tested by the substrings of their message. Apart from
// test_support.hpp so that tests without an arm model (tools/launch) use it too.

#include <string>

#include <gtest/gtest.h>

namespace trocar::test {

//! The message of the `Exception` that `f()` throws; the test fails (saying `if_none`), and "" is
//! returned, when it throws none.
template <typename Exception, typename F>
std::string thrown_message(F&& f, const char* if_none = "expected an exception") {
  try {
    f();
  } catch (const Exception& e) {
    return e.what();
  }
  ADD_FAILURE() << if_none;
  return "";
}

}  // namespace trocar::test
