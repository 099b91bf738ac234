// The provenance block of every command's summary.json (io/provenance.h, issue 12 part 5, issue 16 part 1):
// the version, the command line exactly as run, every option's resolved value (defaults included), each
// input's size and SHA-256 against sha256sum's, the thread count, stage times within the wall time; --quiet
// prints nothing on stderr.
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "cli/cli_support.h"

using namespace osteomap::test;
using Catch::Matchers::Contains;
namespace fs = std::filesystem;

namespace {

//! The spine phantom at 2 mm (small and quick), shared by the cases below.
const fs::path& phantom() {
  static TempDir d("cli_provenance_phantom");
  static const fs::path p = [] {
    const fs::path out = d.path() / "spine";
    REQUIRE(run(d, "--quiet phantom spine --out " + q(out.string()) + " --spacing 2,2,2 --seed 3").rc == 0);
    return out;
  }();
  return p;
}

std::string sha256sum_of(const fs::path& p) {
  const fs::path out = p.string() + ".sum";
  REQUIRE(std::system(("sha256sum " + q(p.string()) + " > " + q(out.string())).c_str()) == 0);
  std::ifstream f(out);
  std::string digest;
  f >> digest;
  fs::remove(out);
  return digest;
}

//! Runs osteomap with `args` (each one argument, quoted for the shell) and checks the provenance block of
//! DIR/summary.json against what was run; returns the block.
nlohmann::ordered_json run_and_check(const TempDir& d, const std::vector<std::string>& args,
                                     const fs::path& out_dir,
                                     const std::vector<std::string>& expected_stages) {
  std::string line;
  for (const auto& a : args) line += (line.empty() ? "" : " ") + q(a);
  const Run r = run(d, line);
  INFO(line << "\n" << r.err);
  REQUIRE(r.rc == 0);
  CHECK(r.err.empty());  // every run here is --quiet: nothing on stderr on success
  const auto js = nlohmann::ordered_json::parse(read_text(out_dir / "summary.json"));
  REQUIRE(js.contains("provenance"));
  const auto& p = js["provenance"];
  CHECK_FALSE(p["osteomap"]["version"].get<std::string>().empty());
  CHECK(p["osteomap"]["project_version"] == OSTEOMAP_VERSION);
  CHECK(p["osteomap"]["build_type"] == "Release");
  // argv as given: the program, then exactly the arguments run.
  const auto argv = p["argv"].get<std::vector<std::string>>();
  REQUIRE(argv.size() == args.size() + 1);
  CHECK(argv[0] == OSTEOMAP_EXE);
  CHECK(std::vector<std::string>(argv.begin() + 1, argv.end()) == args);
  // Every input hashed: its size and sha256 as the file system and sha256sum say.
  CHECK_FALSE(p["inputs"].empty());
  for (const auto& in : p["inputs"]) {
    const fs::path f = in["path"].get<std::string>();
    INFO(f);
    CHECK(in["sha256"] == sha256sum_of(f));
    CHECK(in["size_bytes"].get<std::uintmax_t>() == fs::file_size(f));
  }
  // --threads 1 was given: the run used one thread.
  CHECK(p["threads"] == 1);
  CHECK(p["threads_option"] == 1);
  CHECK(p["options"]["--threads"] == "1");
  CHECK(p["options"]["--quiet"] == "true");
  // Stage times: the expected stages, each ≥ 0, their sum within the wall time.
  double sum = 0;
  std::vector<std::string> stages;
  for (const auto& [name, ms] : p["stages_ms"].items()) {
    stages.push_back(name);
    CHECK(ms.get<double>() >= 0.0);
    sum += ms.get<double>();
  }
  CHECK(stages == expected_stages);
  CHECK(sum <= p["wall_ms"].get<double>());
  CHECK(p["wall_ms"].get<double>() > 0.0);
  CHECK_THAT(p["start_utc"].get<std::string>(), Contains("T"));
  CHECK_FALSE(p["host_os"].get<std::string>().empty());
  return p;
}

}  // namespace

TEST_CASE("cli provenance: mesh and map record the command line, options, inputs and stages",
          "[cli][provenance]") {
  TempDir d("cli_provenance_map");
  const fs::path ph = phantom();
  const std::string ct = (ph / "phantom_ct.nii.gz").string(),
                    mask = (ph / "phantom_seg-vert_msk.nii.gz").string();
  {
    const fs::path out = d.path() / "mesh";
    const auto p =
        run_and_check(d,
                      {"--threads", "1", "--quiet", "mesh", "--labels", mask, "--image", ct, "--only",
                       "20,21", "--convention", "verse", "--format", "ply", "--out", out.string()},
                      out, {"read", "hash_inputs", "surfaces", "write"});
    const auto& o = p["options"];
    CHECK(o["--labels"] == mask);
    CHECK(o["--only"] == "20,21");
    CHECK(o["--convention"] == "verse");
    CHECK(o["--sigma"] == "0.7");                // not given: its default
    CHECK(o["--largest-component"] == "false");  // a flag not given
    CHECK(o["--no-volume-preservation"] == "false");
    CHECK(p["inputs"].size() == 2);
    CHECK(p["inputs"][0]["role"] == "labels");
    CHECK(p["job"]["out_dir"] == out.string());
    CHECK(p["command"] == "mesh");
    // The rest of mesh's summary.json: the meshes.csv rows and the options as run.
    const auto js = nlohmann::json::parse(read_text(out / "summary.json"));
    CHECK(js["surfaces"].size() == 2);
    CHECK(js["options"]["sigma_vox"] == 0.7);
  }
  {
    const fs::path out = d.path() / "map";
    const auto p =
        run_and_check(d,
                      {"--threads", "1", "--quiet", "map", "--image", ct, "--labels", mask, "--only", "20",
                       "--convention", "verse", "--radius", "4", "--trilinear", "--out", out.string()},
                      out, {"read", "hash_inputs", "surfaces", "texture", "write"});
    const auto& o = p["options"];
    CHECK(o["--radius"] == "4");
    CHECK(o["--trilinear"] == "true");
    CHECK(o["--criteria"] == "euclidean,internal,external");  // default
    CHECK(o["--inside"] == "auto");
    CHECK(o["--normal-depth"] == "0,2");  // a list's default as the list would be given
    CHECK(o["--mesh"] == "");             // an option without a value
    CHECK(p["inputs"].size() == 2);
  }
  {  // --mesh: the mesh file is an input too
    const fs::path out = d.path() / "map_mesh";
    const std::string mesh = (d.path() / "mesh" / "L1.ply").string();
    const auto p = run_and_check(
        d, {"--threads", "1", "--quiet", "map", "--image", ct, "--mesh", mesh, "--out", out.string()}, out,
        {"read", "hash_inputs", "texture", "write"});
    CHECK(p["inputs"][1]["role"] == "mesh");
  }
}

TEST_CASE("cli provenance: spine, followup and robustness", "[cli][provenance]") {
  TempDir d("cli_provenance_more");
  const fs::path ph = phantom();
  const std::string ct = (ph / "phantom_ct.nii.gz").string(),
                    mask = (ph / "phantom_seg-vert_msk.nii.gz").string();
  {
    const fs::path out = d.path() / "spine";
    const auto p =
        run_and_check(d,
                      {"--threads", "1", "--quiet", "spine", "--image", ct, "--labels", mask, "--centroids",
                       (ph / "phantom_seg-subreg_ctd.json").string(), "--only", "22", "--no-stability",
                       "--format", "none", "--no-plots", "--out", out.string()},
                      out, {"read", "surfaces", "texture_regions", "hash_inputs", "write"});
    CHECK(p["options"]["--no-stability"] == "true");
    CHECK(p["options"]["--regions"] == "canal");
    CHECK(p["inputs"].size() == 3);
  }
  {
    const fs::path out = d.path() / "robustness";
    const auto p = run_and_check(
        d, {"--threads",    "1",     "--quiet", "robustness", "--image", ct,          "--labels", mask,
            "--convention", "verse", "--only",  "21",         "--noise", "dilate6:1", "--seeds",  "2",
            "--format",     "none",  "--out",   out.string()},
        out, {"read", "hash_inputs", "benchmark", "write"});
    CHECK(p["options"]["--seeds"] == "2");
    CHECK(p["options"]["--inside"] == "exact");
  }
  {
    const fs::path w = d.path() / "wrist";
    REQUIRE(run(d, "--quiet phantom wrist --out " + q(w.string()) + " --spacing 0.8,0.8,1.2 --seed 3").rc ==
            0);
    const fs::path out = d.path() / "followup";
    const auto p = run_and_check(d,
                                 {"--threads",
                                  "1",
                                  "--quiet",
                                  "followup",
                                  "--baseline-image",
                                  (w / "baseline_image.nii.gz").string(),
                                  "--baseline-labels",
                                  (w / "baseline_labels.nii.gz").string(),
                                  "--followup-image",
                                  (w / "followup_image.nii.gz").string(),
                                  "--followup-labels",
                                  (w / "followup_labels.nii.gz").string(),
                                  "--convention",
                                  "wrist",
                                  "--only",
                                  "2",
                                  "--registration",
                                  "surface",
                                  "--format",
                                  "ply",
                                  "--out",
                                  out.string()},
                                 out, {"read", "hash_inputs", "surfaces", "registration_texture", "write"});
    CHECK(p["inputs"].size() == 4);
    CHECK(p["options"]["--registration"] == "surface");
    CHECK(p["options"]["--epsilon"] == "1,0.5,0.2");
    // Without --quiet: one progress line per bone.
    const Run r =
        run(d, "--threads 1 followup --baseline-image " + q((w / "baseline_image.nii.gz").string()) +
                   " --baseline-labels " + q((w / "baseline_labels.nii.gz").string()) + " --followup-image " +
                   q((w / "followup_image.nii.gz").string()) + " --followup-labels " +
                   q((w / "followup_labels.nii.gz").string()) +
                   " --convention wrist --only 2,7 --registration surface --format ply --out " +
                   q(d.str("followup_loud")));
    REQUIRE(r.rc == 0);
    CHECK_THAT(r.err, Contains("osteomap: follow-up lunate (1/2)\nosteomap: follow-up capitate (2/2)\n"));
  }
}

TEST_CASE("cli progress: one whole line per vertebra, bone and noisy run on stderr; --quiet silences it",
          "[cli][provenance]") {
  TempDir d("cli_progress");
  const fs::path ph = phantom();
  const std::string ct = q((ph / "phantom_ct.nii.gz").string()),
                    mask = q((ph / "phantom_seg-vert_msk.nii.gz").string());
  auto every_line_whole = [](const std::string& err) {
    std::istringstream s(err);
    std::string line;
    int n = 0;
    while (std::getline(s, line)) {
      INFO(line);
      CHECK(line.rfind("osteomap: ", 0) == 0);  // never two lines run together
      ++n;
    }
    return n;
  };
  const std::string spine = "spine --image " + ct + " --labels " + mask +
                            " --only 21,22 --no-stability --format none --no-plots --out ";
  const Run s = run(d, "--threads 2 " + spine + q(d.str("spine")));
  REQUIRE(s.rc == 0);
  CHECK_THAT(s.err, Contains("osteomap: spine phantom L2 (1/2, "));
  CHECK_THAT(s.err, Contains("osteomap: spine phantom L3 (2/2, "));
  CHECK(every_line_whole(s.err) >= 3);

  // Noisy runs end on worker threads, in any order: each one line, none interleaved.
  const std::string rob =
      "robustness --image " + ct + " --labels " + mask +
      " --convention verse --only 21 --noise dilate6:1,2 --seeds 1,2 --format none --out ";
  const Run r = run(d, "--threads 2 " + rob + q(d.str("rob")));
  REQUIRE(r.rc == 0);
  for (int k = 1; k <= 4; ++k)
    CHECK_THAT(r.err, Contains("osteomap: robustness run " + std::to_string(k) + "/4 done: dilate6 "));
  CHECK(every_line_whole(r.err) >= 5);

  // --quiet: nothing at all on stderr, the same outputs.
  const Run sq = run(d, "--quiet --threads 2 " + spine + q(d.str("spine_quiet")));
  REQUIRE(sq.rc == 0);
  CHECK(sq.err.empty());
  CHECK(summary_without_provenance(d.path() / "spine" / "summary.json") ==
        summary_without_provenance(d.path() / "spine_quiet" / "summary.json"));
  CHECK(read_text(d.path() / "spine" / "vertebrae.csv") ==
        read_text(d.path() / "spine_quiet" / "vertebrae.csv"));
  const Run rq = run(d, "--quiet --threads 2 " + rob + q(d.str("rob_quiet")));
  REQUIRE(rq.rc == 0);
  CHECK(rq.err.empty());
}

TEST_CASE("cli provenance: the phantom commands write summary.json with their options and every file",
          "[cli][provenance]") {
  TempDir d("cli_provenance_phantoms");
  struct Case {
    std::string command, args;
    std::vector<std::pair<std::string, std::string>> options;  // given and defaults, as resolved
  };
  const std::vector<Case> cases = {
      {"phantom spine",
       "--spacing 2,2,2 --seed 3 --osteoporotic L3",
       {{"--seed", "3"}, {"--spacing", "2,2,2"}, {"--noise", "20"}, {"--osteoporotic", "L3"}}},
      {"phantom wrist",
       "--spacing 1,1,1 --seed 2 --erosions 2",
       {{"--seed", "2"},
        {"--spacing", "1,1,1"},
        {"--erosions", "2"},
        {"--noise-model", "rician"},
        {"--healing", "true"}}},
  };
  for (const Case& c : cases) {
    INFO(c.command);
    const fs::path out = d.path() / c.command.substr(8);
    const Run r = run(d, "--quiet --threads 1 " + c.command + " --out " + q(out.string()) + " " + c.args);
    INFO(r.err);
    REQUIRE(r.rc == 0);
    CHECK(r.err.empty());
    const auto js = nlohmann::ordered_json::parse(read_text(out / "summary.json"));
    CHECK(js["command"] == c.command);
    // "files" names exactly what the folder holds.
    std::vector<std::string> listed = js["files"].get<std::vector<std::string>>(), present;
    for (const auto& e : fs::directory_iterator(out)) present.push_back(e.path().filename().string());
    std::sort(listed.begin(), listed.end());
    std::sort(present.begin(), present.end());
    CHECK(listed == present);
    const auto& p = js["provenance"];
    CHECK(p["command"] == c.command);
    CHECK(p["threads"] == 1);
    CHECK(p["inputs"].empty());  // a phantom reads nothing
    for (const auto& [name, value] : c.options) {
      INFO(name);
      REQUIRE(p["options"].contains(name));
      CHECK(p["options"][name] == value);
    }
    std::vector<std::string> stages;
    for (const auto& [name, ms] : p["stages_ms"].items()) stages.push_back(name);
    CHECK(stages == std::vector<std::string>{"sample", "write"});
  }
}
