// `osteomap followup --manifest` and `osteomap followup-dataset` (issue 13): every pair of a CSV manifest run
// into DIR/<subject>/ with the bytes of `osteomap followup --out DIR/<subject>`, a broken pair recorded and
// listed with its error while the others complete, the data-set tables every pair's rows with a leading
// subject column (checked against the pairs' own tables), the same bytes for 1 thread and for all, and
// followup-dataset on the pair folders writing the same tables. Two small wrist phantoms (~5 s).
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "cli_support.h"

using namespace osteomap::test;
using Catch::Matchers::Contains;
using Catch::Matchers::StartsWith;
namespace fs = std::filesystem;

namespace {

const char* kArgs = " --convention wrist --registration surface --only 1,2 --format ply";

//! Every file under `dir` (relative paths), for comparing two output folders.
std::set<std::string> tree(const fs::path& dir) {
  std::set<std::string> s;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) s.insert(fs::relative(e.path(), dir).generic_string());
  return s;
}

//! A CSV file as its header and rows of cells, in order.
struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
};
Table table(const fs::path& p) {
  Table t;
  std::istringstream in(read_text(p));
  std::string line;
  for (bool first = true; std::getline(in, line); first = false)
    (first ? t.header : t.rows.emplace_back()) = split_csv_line(line);
  return t;
}

void check_same_folder(const fs::path& a, const fs::path& b) {
  INFO(a.string() << " vs " << b.string());
  const auto files = tree(a);
  REQUIRE(files == tree(b));
  for (const auto& f : files) {
    INFO(f);
    CHECK(comparable_bytes(a / f) == comparable_bytes(b / f));
  }
}

}  // namespace

TEST_CASE("cli: followup --manifest runs every pair, records a broken one, writes the data-set tables",
          "[cli][followup][cohort]") {
  TempDir d("cli_followup_manifest");
  for (int s = 1; s <= 2; ++s)
    REQUIRE(run(d, "--quiet phantom wrist --out " + q(d.str("w" + std::to_string(s))) + " --seed " +
                       std::to_string(s) + " --spacing 1.2,1.2,1.8 --erosions 2")
                .rc == 0);
  // A broken pair: its baseline image truncated (a bad download).
  fs::create_directories(d.path() / "bad");
  const std::string img = read_text(d.path() / "w1" / "baseline_image.nii.gz");
  write_text(d.path() / "bad" / "baseline_image.nii.gz", img.substr(0, img.size() / 3));
  std::string csv = "subject,baseline_image,baseline_labels,followup_image,followup_labels\n";
  for (const char* s : {"w1", "broken", "w2"}) {
    const std::string b = std::string(s) == "broken" ? "bad" : s, w = std::string(s) == "broken" ? "w1" : s;
    csv += std::string(s) + "," + b + "/baseline_image.nii.gz," + w + "/baseline_labels.nii.gz," + w +
           "/followup_image.nii.gz," + w + "/followup_labels.nii.gz\n";
  }
  write_text(d.path() / "pairs.csv", csv);

  // --list-cases: the pairs with their paths resolved against the manifest's folder.
  const Run list = run(d, "--quiet followup --manifest " + q(d.str("pairs.csv")) + " --list-cases");
  REQUIRE(list.rc == 0);
  CHECK_THAT(list.out, StartsWith("subject,baseline_image,baseline_labels,followup_image,followup_labels\n"));
  CHECK_THAT(list.out, Contains("broken," + d.str("bad") + "/baseline_image.nii.gz," + d.str("w1") +
                                "/baseline_labels.nii.gz,"));

  const Run r =
      run(d, "--quiet followup --manifest " + q(d.str("pairs.csv")) + kArgs + " --out " + q(d.str("ds")));
  INFO(r.out << r.err);
  REQUIRE(r.rc == 3);  // one pair failed, the others written
  CHECK_THAT(r.err, Contains("1 of 3 pairs failed"));
  CHECK_THAT(r.out, Contains("broken: failed: "));
  const fs::path ds = d.path() / "ds";
  // The broken pair: failed.json with its error, listed in followup_pairs.csv.
  const nlohmann::json failed = nlohmann::json::parse(read_text(ds / "broken" / "failed.json"));
  CHECK(failed["exit_code"] == 2);
  CHECK(failed["error"] == "IoError");
  CHECK_THAT(failed["reason"].get<std::string>(), Contains("baseline_image.nii.gz") && Contains("truncated"));
  const Table pairs = table(ds / "followup_pairs.csv");
  REQUIRE(pairs.header == std::vector<std::string>{"subject", "status", "folder"});
  REQUIRE(pairs.rows.size() == 3);
  CHECK(pairs.rows[0] == std::vector<std::string>{"w1", "ok", "w1"});
  CHECK(pairs.rows[1][0] == "broken");
  CHECK(pairs.rows[1][1] == "failed: " + failed["reason"].get<std::string>());
  CHECK(pairs.rows[2] == std::vector<std::string>{"w2", "ok", "w2"});

  // Each good pair: the bytes of a single `followup --out` (summary.json up to its provenance).
  for (const char* s : {"w1", "w2"}) {
    const std::string w = s;
    const Run one =
        run(d, "--quiet followup --baseline-image " + q(d.str(w + "/baseline_image.nii.gz")) +
                   " --baseline-labels " + q(d.str(w + "/baseline_labels.nii.gz")) + " --followup-image " +
                   q(d.str(w + "/followup_image.nii.gz")) + " --followup-labels " +
                   q(d.str(w + "/followup_labels.nii.gz")) + kArgs + " --out " + q(d.str("single/" + w)));
    REQUIRE(one.rc == 0);
    check_same_folder(ds / w, d.path() / "single" / w);
  }
  // The data-set tables: every good pair's rows in order, with its subject in front (the oracle: the pairs'
  // own tables).
  for (const char* t : {"bones", "sites", "oedema_sites"}) {
    INFO(t);
    const Table all = table(ds / ("followup_" + std::string(t) + ".csv"));
    std::vector<std::vector<std::string>> expect;
    for (const char* s : {"w1", "w2"}) {
      const Table one = table(ds / s / (std::string(t) + ".csv"));
      std::vector<std::string> head{"subject"};
      head.insert(head.end(), one.header.begin(), one.header.end());
      CHECK(all.header == head);
      for (auto row : one.rows) {
        row.insert(row.begin(), s);
        expect.push_back(row);
      }
    }
    CHECK(all.rows == expect);
    if (std::string(t) == "bones") CHECK(all.rows.size() == 4);  // 2 bones x 2 pairs
  }

  // One thread: the same bytes.
  REQUIRE(run(d, "--quiet --threads 1 followup --manifest " + q(d.str("pairs.csv")) + kArgs + " --out " +
                     q(d.str("ds1")))
              .rc == 3);
  check_same_folder(ds, d.path() / "ds1");

  // osteomap report on the data set: a section per good pair with its meshes (its PLY files), the broken
  // pair named in the page and on stderr.
  const Run rep = run(d, "--quiet report " + q(ds.string()));
  INFO(rep.err);
  REQUIRE(rep.rc == 0);
  CHECK_THAT(rep.err, Contains("follow-up broken: failed: "));
  {
    const std::string html = read_text(ds / "report.html");
    const std::string key = "<script type=\"application/json\" id=\"osteomap-data\">";
    const auto a = html.find(key), b = html.find("</script>", a);
    REQUIRE((a != std::string::npos && b != std::string::npos));
    const nlohmann::json data = nlohmann::json::parse(html.substr(a + key.size(), b - a - key.size()));
    const auto& list = data.at("cohort").at("subjects");
    REQUIRE(list.size() == 3);
    CHECK(list[1]["subject"] == "broken");
    CHECK(list[1]["run"] == -1);
    CHECK(list[1]["status"] == pairs.rows[1][1]);
    for (std::size_t i : {std::size_t(0), std::size_t(2)}) {
      const std::string w = list[i]["subject"];
      INFO(w);
      const auto& section = data["runs"].at(list[i]["run"].get<std::size_t>());
      std::map<std::string, std::string> ply_heads;  // mesh name -> its PLY header
      for (const auto& e : fs::directory_iterator(ds / w / "meshes")) {
        const std::string text = read_text(e.path());
        ply_heads["meshes/" + e.path().stem().string()] = text.substr(0, text.find("end_header"));
      }
      REQUIRE(section["meshes"].size() == ply_heads.size());
      REQUIRE(ply_heads.size() == 2);  // --only 1,2
      for (const auto& m : section["meshes"]) {
        const std::string& head = ply_heads.at(m["name"].get<std::string>());
        CHECK_THAT(head, Contains("element vertex " + std::to_string(m["vertices"].get<int>()) + "\n"));
        CHECK_THAT(head, Contains("element face " + std::to_string(m["faces"].get<int>()) + "\n"));
      }
    }
  }

  // --report with --manifest: that page, written by the run itself (then exit 3 for the broken pair).
  const Run withr = run(d, "--quiet followup --manifest " + q(d.str("pairs.csv")) + kArgs +
                               " --report --out " + q(d.str("dsr")));
  CHECK(withr.rc == 3);
  CHECK_THAT(withr.out, Contains("report.html"));
  CHECK(fs::is_regular_file(d.path() / "dsr" / "report.html"));

  // followup-dataset on the pair folders (the workflow's step): the same tables.
  const Run j = run(d, "--quiet followup-dataset " + q(d.str("ds/w1")) + " " + q(d.str("ds/broken")) + " " +
                           q(d.str("ds/w2")) + " --out " + q(d.str("joined")));
  INFO(j.err);
  CHECK(j.rc == 3);
  for (const char* t : {"pairs", "bones", "sites", "oedema_sites"}) {
    const std::string n = "followup_" + std::string(t) + ".csv";
    // folder is relative to the tables' folder: "../ds/w1" from joined/, so compare that column aside.
    if (std::string(t) == "pairs") {
      const Table a = table(d.path() / "joined" / n);
      REQUIRE(a.rows.size() == 3);
      CHECK(a.rows[0] == std::vector<std::string>{"w1", "ok", "../ds/w1"});
      CHECK(a.rows[1][1] == pairs.rows[1][1]);
      continue;
    }
    CHECK(read_text(d.path() / "joined" / n) == read_text(ds / n));
  }
  // A folder that did not finish (neither bones.csv nor failed.json) is a failed pair, named.
  fs::create_directories(d.path() / "ds" / "w3");
  const Run k = run(d, "--quiet followup-dataset " + q(d.str("ds/w1")) + " " + q(d.str("ds/w3")) + " --out " +
                           q(d.str("ds")));
  CHECK(k.rc == 3);
  CHECK_THAT(read_text(ds / "followup_pairs.csv"),
             Contains("w3,failed: ") && Contains("no bones.csv or failed.json"));
  // Without --manifest the four paths are required; --list-cases needs --manifest.
  CHECK(run(d, "--quiet followup --out " + q(d.str("x"))).rc == 2);
  const Run lc = run(d, "--quiet followup --list-cases");
  CHECK(lc.rc == 2);
  CHECK_THAT(lc.err, Contains("--list-cases needs --manifest"));
}
