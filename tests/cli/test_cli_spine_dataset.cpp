// End-to-end tests of the per-subject / data-set split of `osteomap spine` (issue 13): --list-cases, one case
// per process with --subject and --record-failure, then `osteomap spine-dataset` on their folders, whose
// data-set files must be the bytes of the single-process `osteomap spine --verse` run on the same subjects.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "cli_support.h"

using namespace osteomap::test;
using Catch::Matchers::Contains;
namespace fs = std::filesystem;

namespace {

const char* kOptions = " --no-stability --criteria internal,external --format ply";

//! A VerSe layout: sub-a (seed 1, its centroid file), sub-b (seed 2, osteoporotic L3, centroids estimated),
//! sub-c (its CT truncated to a third: a refused input).
fs::path make_verse(const TempDir& d) {
  const fs::path root = d.path() / "verse";
  int seed = 0;
  for (const std::string sub : {"sub-a", "sub-b", "sub-c"}) {
    const fs::path ph = d.path() / ("ph_" + sub);
    const std::string extra = sub == "sub-b" ? " --osteoporotic L3" : "";
    REQUIRE(run(d, "--quiet phantom spine --out " + q(ph.string()) + " --spacing 2,2,2.5 --seed " +
                       std::to_string(++seed) + extra)
                .rc == 0);
    fs::create_directories(root / "rawdata" / sub);
    fs::create_directories(root / "derivatives" / sub);
    fs::copy_file(ph / "phantom_ct.nii.gz", root / "rawdata" / sub / (sub + "_ct.nii.gz"));
    fs::copy_file(ph / "phantom_seg-vert_msk.nii.gz",
                  root / "derivatives" / sub / (sub + "_seg-vert_msk.nii.gz"));
    if (sub == "sub-a")
      fs::copy_file(ph / "phantom_seg-subreg_ctd.json",
                    root / "derivatives" / sub / (sub + "_seg-subreg_ctd.json"));
  }
  const fs::path bad = root / "rawdata" / "sub-c" / "sub-c_ct.nii.gz";
  const std::string bytes = read_text(bad);
  write_text(bad, bytes.substr(0, bytes.size() / 3));
  return root;
}

//! `osteomap spine` on one case of a --list-cases row.
Run run_case(const TempDir& d, const std::map<std::string, std::string>& c, const fs::path& out,
             const std::string& options = kOptions) {
  std::string a = "--quiet spine --image " + q(c.at("image")) + " --labels " + q(c.at("labels")) +
                  " --subject " + q(c.at("subject")) + " --record-failure --out " + q(out.string()) + options;
  if (!c.at("centroids").empty()) a += " --centroids " + q(c.at("centroids"));
  return run(d, a);
}

//! Built once per test run: the VerSe layout, its single-process run (direct), its cases as listed, each run
//! in its own process into out/<subject>, and the data-set step over them (out).
struct Cohort {
  TempDir d{"cli_spine_dataset"};
  fs::path root, direct, out;
  Run listed, dataset;
  std::vector<Run> case_runs;
  Csv cases;
};

const Cohort& cohort() {
  static Cohort c;
  static const bool done = [] {
    c.root = make_verse(c.d);
    c.direct = c.d.path() / "direct";
    c.out = c.d.path() / "out";
    const Run r =
        run(c.d, "--quiet spine --verse " + q(c.root.string()) + " --out " + q(c.direct.string()) + kOptions);
    INFO(r.out << r.err);
    REQUIRE(r.rc == 3);  // sub-c fails
    c.listed = run(c.d, "--quiet spine --verse " + q(c.root.string()) + " --list-cases");
    REQUIRE(c.listed.rc == 0);
    write_text(c.d.path() / "cases.csv", c.listed.out);
    c.cases = read_csv(c.d.path() / "cases.csv");
    std::string dirs;
    for (const auto& row : c.cases.rows) {
      c.case_runs.push_back(run_case(c.d, row, c.out / row.at("subject")));
      dirs += " " + q((c.out / row.at("subject")).string());
    }
    c.dataset = run(c.d, "--quiet spine-dataset" + dirs + " --out " + q(c.out.string()));
    return true;
  }();
  (void)done;
  return c;
}

//! spine --list-cases prints the cases as spine --verse reads them
void check_0(const Cohort& c) {
  CHECK(c.cases.header == std::vector<std::string>{"subject", "image", "labels", "centroids"});
  REQUIRE(c.cases.rows.size() == 3);
  CHECK(c.cases.rows[0].at("subject") == "sub-a");
  CHECK(c.cases.rows[0].at("image") == (c.root / "rawdata" / "sub-a" / "sub-a_ct.nii.gz").string());
  CHECK(c.cases.rows[0].at("labels") ==
        (c.root / "derivatives" / "sub-a" / "sub-a_seg-vert_msk.nii.gz").string());
  CHECK(c.cases.rows[0].at("centroids") ==
        (c.root / "derivatives" / "sub-a" / "sub-a_seg-subreg_ctd.json").string());
  CHECK(c.cases.rows[1].at("centroids").empty());
}

//! spine --record-failure: a refused case records its error in failed.json
void check_1(const Cohort& c) {
  REQUIRE(c.case_runs.size() == 3);
  CHECK(c.case_runs[0].rc == 0);
  CHECK(c.case_runs[1].rc == 0);
  CHECK(c.case_runs[2].rc == 2);
  CHECK_THAT(c.case_runs[2].err, Contains("failed.json"));
  const auto failed = nlohmann::json::parse(read_text(c.out / "sub-c" / "failed.json"));
  CHECK(failed["subject"] == "sub-c");
  CHECK(failed["exit_code"] == 2);
  CHECK(failed["error"] == "IoError");
  CHECK_THAT(failed["reason"].get<std::string>(), Contains("sub-c_ct.nii.gz"));
  CHECK_FALSE(fs::exists(c.out / "sub-c" / "summary.json"));
}

//! spine-dataset on per-subject folders writes the bytes of spine --verse
void check_2(const Cohort& c) {
  INFO(c.dataset.out << c.dataset.err);
  CHECK(c.dataset.rc == 3);
  CHECK_THAT(c.dataset.err, Contains("1 of 3 subjects failed"));
  const std::set<std::string> plots = listing(c.direct / "plots");
  CHECK(plots == listing(c.out / "plots"));
  CHECK(plots.count("cohort_trabecular.svg") == 1);
  CHECK(plots.count("cohort_th_external.svg") == 1);
  for (const std::string f : {"vertebrae.csv", "regions.csv", "subjects.csv", "summary.json"}) {
    INFO(f);
    CHECK(comparable_bytes(c.out / f) == comparable_bytes(c.direct / f));
  }
  for (const auto& p : plots) {
    INFO(p);
    CHECK(read_text(c.out / "plots" / p) == read_text(c.direct / "plots" / p));
  }
  const Csv s = read_csv(c.out / "subjects.csv");
  REQUIRE(s.rows.size() == 3);
  CHECK(s.rows[0].at("status") == "ok");
  CHECK_THAT(s.rows[2].at("status"), Contains("failed: ") && Contains("sub-c_ct.nii.gz"));
  // The osteoporotic L3 of sub-b (trabecular 90 vs 220 HU, the phantom's truth) is flagged within its
  // subject.
  const Csv v = read_csv(c.out / "vertebrae.csv");
  REQUIRE(v.rows.size() == 10);
  int l3 = 0;
  for (const auto& row : v.rows)
    if (row.at("subject") == "sub-b" && row.at("name") == "L3") {
      ++l3;
      CHECK(row.at("outlier") == "1");
    }
  CHECK(l3 == 1);
  // The data-set summary lists each case's meshes where they are (the names spine --verse gives them).
  const auto summary = nlohmann::json::parse(read_text(c.out / "summary.json"));
  CHECK(summary["convention"] == "verse");
  const std::string mesh = summary["subjects"][0]["vertebrae"][0]["files"][0];
  CHECK(mesh == "sub-a/meshes/L1.ply");
  CHECK(fs::is_regular_file(c.out / mesh));
  CHECK(summary["provenance"]["command"] == "spine-dataset");
}

//! spine-dataset lists a folder without outputs as a failed subject
void check_3(const Cohort& c) {
  const fs::path o = c.d.path() / "o_missing";
  const Run m = run(c.d, "--quiet spine-dataset " + q((c.out / "sub-a").string()) + " " +
                             q((c.d.path() / "nothing" / "sub-x").string()) + " --out " + q(o.string()));
  CHECK(m.rc == 3);
  const Csv s = read_csv(o / "subjects.csv");
  REQUIRE(s.rows.size() == 2);
  CHECK(s.rows[1].at("subject") == "sub-x");
  CHECK_THAT(s.rows[1].at("status"), Contains("no summary.json or failed.json"));
}

//! spine-dataset refuses cases run with other options, and a data-set folder
void check_4(const Cohort& c) {
  const fs::path other = c.d.path() / "other" / "sub-a";
  REQUIRE(run_case(c.d, c.cases.rows[0], other, " --no-stability --criteria internal --format ply").rc == 0);
  const Run m = run(c.d, "--quiet spine-dataset " + q(other.string()) + " " + q((c.out / "sub-b").string()) +
                             " --out " + q((c.d.path() / "o_mixed").string()));
  CHECK(m.rc == 2);
  CHECK_THAT(m.err, Contains("other options") && Contains("sub-b"));
  CHECK_FALSE(fs::exists(c.d.path() / "o_mixed"));
  const Run ds = run(c.d, "--quiet spine-dataset " + q(c.direct.string()) + " --out " + q(c.d.str("o_ds")));
  CHECK(ds.rc == 2);
  CHECK_THAT(ds.err, Contains("not the output of one case"));
}

//! spine --record-failure leaves no stale marker or summary in a reused folder
void check_5(const Cohort& c) {
  const fs::path f = c.d.path() / "again";
  const std::map<std::string, std::string> sub_a = c.cases.rows[0];
  std::map<std::string, std::string> broken = c.cases.rows[2];
  broken["subject"] = "sub-a";  // the same folder, its input now broken
  CHECK(run_case(c.d, sub_a, f).rc == 0);
  CHECK(run_case(c.d, broken, f).rc == 2);
  CHECK(fs::exists(f / "failed.json"));
  CHECK_FALSE(fs::exists(f / "summary.json"));
  CHECK_FALSE(fs::exists(f / "vertebrae.csv"));
  CHECK(run_case(c.d, sub_a, f).rc == 0);
  CHECK_FALSE(fs::exists(f / "failed.json"));
  CHECK(fs::exists(f / "summary.json"));
}

}  // namespace

// One test case, so that ctest (one process per test case) builds the cohort once.
TEST_CASE("cli: spine per subject, then spine-dataset: the bytes of spine --verse", "[cli][spine][cohort]") {
  const Cohort& c = cohort();
  {
    INFO("spine --list-cases prints the cases as spine --verse reads them");
    check_0(c);
  }
  {
    INFO("spine --record-failure: a refused case records its error in failed.json");
    check_1(c);
  }
  {
    INFO("spine-dataset on per-subject folders writes the bytes of spine --verse");
    check_2(c);
  }
  {
    INFO("spine-dataset lists a folder without outputs as a failed subject");
    check_3(c);
  }
  {
    INFO("spine-dataset refuses cases run with other options, and a data-set folder");
    check_4(c);
  }
  {
    INFO("spine --record-failure leaves no stale marker or summary in a reused folder");
    check_5(c);
  }
}

TEST_CASE("cli: spine --list-cases, --subject and --record-failure refuse misuse", "[cli][spine][cohort]") {
  TempDir d("cli_spine_dataset_misuse");
  const Run a = run(d, "--quiet spine --list-cases --image x --labels y");
  CHECK(a.rc == 2);
  const Run b = run(d, "--quiet spine-dataset --out " + q(d.str("o")));
  CHECK(b.rc == 2);
  CHECK_THAT(b.err, Contains("needs case folders"));
}
