// `osteomap phantom wrist`: files, summary, determinism across thread counts, options, bad arguments.
#include <algorithm>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "cli_support.h"
#include "osteomap/algorithms/wrist_phantom.h"

using Catch::Matchers::Contains;
using namespace osteomap::test;

TEST_CASE("cli: osteomap phantom wrist writes both exams and the ground truth", "[wrist][cli]") {
  TempDir d("cli_wrist");
  const std::string a = d.str("a"), b = d.str("b");
  const Run r = run(d, "--quiet phantom wrist --out " + q(a) + " --spacing 0.8,0.8,1.2 --seed 3");
  INFO(r.err);
  REQUIRE(r.rc == 0);
  CHECK(r.err.empty());  // --quiet
  for (const char* s : {"scaphoid", "mc5", "site 0", "(healing)", "wrote", "followup_eroded_truth.nii.gz"})
    CHECK_THAT(r.out, Contains(s));
  const std::set<std::string> files = listing(a);
  for (const std::string& f : osteomap::wrist_phantom_files()) CHECK(files.count(f) == 1);
  CHECK(files.count("summary.json") == 1);  // the provenance of the run
  CHECK(files.size() == osteomap::wrist_phantom_files().size() + 1);
  const nlohmann::json j = nlohmann::json::parse(read_text(std::filesystem::path(a) / "wrist_phantom.json"));
  CHECK(j["seed"] == 3);
  CHECK(j["options"]["erosions"] == 4);
  CHECK(j["sites"].size() == 5);
  CHECK(j["sites"][4]["healing"] == true);
  CHECK(j["bones"].size() == 15);
  CHECK(j["options"]["spacing_mm"][2].get<double>() == 1.2);

  // The same seed with one thread: byte-identical files.
  const Run r1 =
      run(d, "--quiet --threads 1 phantom wrist --out " + q(b) + " --spacing 0.8,0.8,1.2 --seed 3");
  REQUIRE(r1.rc == 0);
  for (const std::string& f : osteomap::wrist_phantom_files()) {
    INFO(f);
    CHECK(read_text(std::filesystem::path(a) / f) == read_text(std::filesystem::path(b) / f));
  }
  CHECK(r1.out.substr(0, r1.out.find("wrote")) == r.out.substr(0, r.out.find("wrote")));  // the same summary

  // Options reach the phantom.
  const std::string c = d.str("c");
  const Run r2 =
      run(d, "--quiet phantom wrist --out " + q(c) +
                 " --spacing 1 --seed 4 --erosions 2 --no-healing --noise 0.05 --noise-model gaussian");
  INFO(r2.err);
  REQUIRE(r2.rc == 0);
  const nlohmann::json k = nlohmann::json::parse(read_text(std::filesystem::path(c) / "wrist_phantom.json"));
  CHECK(k["sites"].size() == 2);
  CHECK(k["options"]["healing"] == false);
  CHECK(k["options"]["noise_model"] == "gaussian");
  CHECK(k["options"]["noise_sigma"].get<double>() == 0.05);
  CHECK(k["sites"][0]["bone"] != k["sites"][1]["bone"]);  // two erosions on two bones
  CHECK(r2.out.find("(healing)") == std::string::npos);
}

TEST_CASE("cli: osteomap phantom wrist rejects bad arguments with one line", "[wrist][cli]") {
  TempDir d("cli_wrist_bad");
  const std::pair<std::string, std::string> bad[] = {
      {"--spacing 0", "spacing"},       {"--spacing 1,x,1", "--spacing"},
      {"--spacing 1,1", "--spacing"},   {"--spacing 3", "spacing"},
      {"--spacing 0.05", "2^27"},       {"--noise -0.1", "noise"},
      {"--noise 0.5", "noise"},         {"--noise-model rice", "--noise-model"},
      {"--erosions 13", "erosions"},    {"--erosions -1", "erosions"},
      {"--erosions two", "--erosions"}, {"--seed -1", "--seed"},
      {"--seed 1.5", "--seed"}};
  for (const auto& [args, what] : bad) {
    INFO(args);
    const Run r = run(d, "phantom wrist --out " + q(d.str("x")) + " " + args);
    CHECK(r.rc == 2);
    CHECK_THAT(r.err, Contains(what));
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
    CHECK_FALSE(std::filesystem::exists(d.str("x")));  // nothing written
  }
  const Run r = run(d, "phantom wrist --spacing 1");
  CHECK(r.rc == 2);  // --out is required
  CHECK_THAT(r.err, Contains("--out"));
}
