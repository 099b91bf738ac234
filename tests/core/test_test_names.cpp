// The test suite itself: ctest runs each Catch test case by name (catch_discover_tests), and a name with a
// ';' is split by CMake into a list, so ctest asked for a part of the name, matched nothing and reported a
// pass: 22 test cases never ran (found while merging the follow-up work, issue 14). This guard fails the
// suite when such a name comes back.
#include <catch2/catch.hpp>
#include <string>

TEST_CASE("test names: no test case name holds a ';' (ctest would run nothing and pass)", "[meta]") {
  int n = 0;
  for (const auto& t : Catch::getRegistryHub().getTestCaseRegistry().getAllTests()) {
    INFO(t.name);
    CHECK(t.name.find(';') == std::string::npos);
    ++n;
  }
  CHECK(n > 100);  // the registry is the whole suite
}
