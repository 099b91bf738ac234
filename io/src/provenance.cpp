// The provenance record of every summary.json: build, host, command line, inputs' SHA-256, threads, stages.
#include "osteomap/io/provenance.h"

#include <openssl/evp.h>
#include <sys/utsname.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <stdexcept>
#include <vector>

#include "internal/provenance_json.h"
#include "osteomap/core/errors.h"

namespace osteomap::io {

namespace generated {
extern const char* const version;
extern const char* const project_version;
extern const char* const git_describe;
extern const char* const compiler;
extern const char* const build_type;
}  // namespace generated

namespace fs = std::filesystem;

const BuildInfo& build_info() {
  static const BuildInfo info{generated::version, generated::project_version, generated::git_describe,
                              generated::compiler, generated::build_type};
  return info;
}

std::string host_os() {
  std::string out;
  struct utsname u;
  if (uname(&u) == 0) out = std::string(u.sysname) + " " + u.release + " " + u.machine;
  std::ifstream f("/etc/os-release");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("PRETTY_NAME=", 0) != 0) continue;
    std::string v = line.substr(12);
    if (v.size() >= 2 && (v.front() == '"' || v.front() == '\'') && v.back() == v.front())
      v = v.substr(1, v.size() - 2);
    out += (out.empty() ? "" : " ") + ("(" + v + ")");
    break;
  }
  return out;
}

namespace {

std::string hex(const unsigned char* d, unsigned n) {
  static const char* digits = "0123456789abcdef";
  std::string s(2 * n, '0');
  for (unsigned i = 0; i < n; ++i) {
    s[2 * i] = digits[d[i] >> 4];
    s[2 * i + 1] = digits[d[i] & 15];
  }
  return s;
}

//! One EVP SHA-256 context, freed on every path.
class Sha256 {
 public:
  Sha256() : ctx_(EVP_MD_CTX_new()) {
    if (!ctx_ || EVP_DigestInit_ex(ctx_, EVP_sha256(), nullptr) != 1) {
      EVP_MD_CTX_free(ctx_);
      throw std::runtime_error("libcrypto: cannot initialise SHA-256");
    }
  }
  ~Sha256() { EVP_MD_CTX_free(ctx_); }
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void update(const void* d, std::size_t n) {
    if (n && EVP_DigestUpdate(ctx_, d, n) != 1) throw std::runtime_error("libcrypto: SHA-256 update failed");
  }
  std::string hex_digest() {
    unsigned char md[EVP_MAX_MD_SIZE];
    unsigned n = 0;
    if (EVP_DigestFinal_ex(ctx_, md, &n) != 1) throw std::runtime_error("libcrypto: SHA-256 final failed");
    return hex(md, n);
  }

 private:
  EVP_MD_CTX* ctx_;
};

}  // namespace

std::string sha256_hex(const void* data, std::size_t size) {
  Sha256 h;
  h.update(data, size);
  return h.hex_digest();
}

std::string sha256_file(const std::string& path, std::uintmax_t* size_bytes) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw IoError("cannot open the file to hash it", path);
  Sha256 h;
  std::vector<unsigned char> buf(std::size_t(1) << 20);
  std::uintmax_t total = 0;
  for (;;) {
    const std::size_t n = std::fread(buf.data(), 1, buf.size(), f);
    h.update(buf.data(), n);
    total += n;
    if (n < buf.size()) break;
  }
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) throw IoError("read error while hashing the file", path);
  if (size_bytes) *size_bytes = total;
  return h.hex_digest();
}

namespace {

//! A directory's regular files, sorted by relative path ('/'-separated, byte order). \throw IoError.
std::vector<std::string> files_under(const std::string& dir) {
  std::vector<std::string> rel;
  std::error_code ec;
  fs::recursive_directory_iterator it(dir, fs::directory_options::follow_directory_symlink, ec), end;
  if (ec) throw IoError("cannot list the folder: " + ec.message(), dir);
  for (; it != end; it.increment(ec)) {
    if (ec) throw IoError("cannot list the folder: " + ec.message(), dir);
    if (it->is_regular_file()) rel.push_back(fs::relative(it->path(), dir).generic_string());
  }
  std::sort(rel.begin(), rel.end());
  return rel;
}

//! The hash jobs of a list of inputs: every file, a directory's members included.
struct HashTask {
  std::string path;
  InputFile* out;
};

}  // namespace

std::vector<InputFile> describe_inputs(const std::vector<std::pair<std::string, std::string>>& role_paths) {
  std::vector<InputFile> out;
  for (const auto& [role, path] : role_paths) {
    if (path.empty()) continue;
    InputFile in;
    in.role = role;
    in.path = path;
    std::error_code ec;
    const auto st = fs::status(path, ec);
    if (ec || !fs::exists(st)) {
      in.error = "not found";
    } else if (fs::is_directory(st)) {
      in.directory = true;
      try {
        for (const auto& rel : files_under(path)) {
          InputFile m;
          m.path = rel;
          in.files.push_back(std::move(m));
        }
      } catch (const IoError& e) {
        in.error = e.what();
      }
    }
    out.push_back(std::move(in));
  }
  std::vector<HashTask> tasks;
  for (auto& in : out) {
    if (!in.error.empty()) continue;
    if (!in.directory) tasks.push_back({in.path, &in});
    for (auto& m : in.files) tasks.push_back({(fs::path(in.path) / m.path).string(), &m});
  }
  // Each file into its own slot: the result does not depend on the thread count.
  tbb::parallel_for(std::size_t(0), tasks.size(), [&](std::size_t i) {
    try {
      tasks[i].out->sha256 = sha256_file(tasks[i].path, &tasks[i].out->size_bytes);
    } catch (const IoError& e) {
      tasks[i].out->error = e.message();
    }
  });
  for (auto& in : out) {
    if (!in.directory || !in.error.empty()) continue;
    std::string listing;
    in.size_bytes = 0;
    for (const auto& m : in.files) {
      if (!m.error.empty() && in.error.empty()) in.error = m.path + ": " + m.error;
      listing += m.sha256 + "  " + m.path + "\n";
      in.size_bytes += m.size_bytes;
    }
    if (in.error.empty()) in.sha256 = sha256_hex(listing.data(), listing.size());
  }
  return out;
}

InputFile describe_input(const std::string& role, const std::string& path) {
  InputFile f;
  f.role = role;
  f.path = path;
  if (path.empty()) {
    f.error = "no path";
    return f;
  }
  return describe_inputs({{role, path}}).at(0);
}

std::string iso8601_utc(std::chrono::system_clock::time_point t) {
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(t.time_since_epoch()).count();
  std::time_t secs = std::time_t(ms / 1000);
  long long frac = ms % 1000;
  if (frac < 0) frac += 1000, --secs;
  std::tm tm{};
  gmtime_r(&secs, &tm);
  char b[64];
  std::snprintf(b, sizeof b, "%04d-%02d-%02dT%02d:%02d:%02d.%03lldZ", tm.tm_year + 1900, tm.tm_mon + 1,
                tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, frac);
  return b;
}

struct RunRecorder::Impl {
  using Clock = std::chrono::steady_clock;
  mutable std::mutex m;
  Provenance p;
  Clock::time_point start = Clock::now();
  std::string open;  //!< the open stage ("" = none)
  Clock::time_point open_since;
  std::vector<std::pair<std::string, Clock::duration>> closed;

  void close(Clock::time_point now) {
    if (open.empty()) return;
    auto it = std::find_if(closed.begin(), closed.end(), [&](const auto& s) { return s.first == open; });
    if (it == closed.end())
      closed.emplace_back(open, now - open_since);
    else
      it->second += now - open_since;
    open.clear();
  }
  void begin(const std::string& name, Clock::time_point now) {
    close(now);
    open = name;
    open_since = now;
  }
};

RunRecorder::RunRecorder(std::string command, Invocation invocation) : impl_(std::make_unique<Impl>()) {
  impl_->p.command = std::move(command);
  impl_->p.invocation = std::move(invocation);
  impl_->p.start_utc = iso8601_utc(std::chrono::system_clock::now());
  impl_->p.build = build_info();
  impl_->p.host_os = host_os();
}

RunRecorder::~RunRecorder() = default;

void RunRecorder::job_field(const std::string& name, const std::string& value) {
  std::lock_guard<std::mutex> lock(impl_->m);
  impl_->p.job.emplace_back(name, value);
}

void RunRecorder::stage(const std::string& name) {
  std::lock_guard<std::mutex> lock(impl_->m);
  impl_->begin(name, Impl::Clock::now());
}

void RunRecorder::end_stage() {
  std::lock_guard<std::mutex> lock(impl_->m);
  impl_->close(Impl::Clock::now());
}

void RunRecorder::hash_inputs(const std::vector<std::pair<std::string, std::string>>& role_paths) {
  std::string before;
  {
    std::lock_guard<std::mutex> lock(impl_->m);
    before = impl_->open;
    impl_->begin("hash_inputs", Impl::Clock::now());
  }
  std::vector<InputFile> in = describe_inputs(role_paths);
  std::lock_guard<std::mutex> lock(impl_->m);
  for (auto& f : in) impl_->p.inputs.push_back(std::move(f));
  if (before.empty())
    impl_->close(Impl::Clock::now());
  else
    impl_->begin(before, Impl::Clock::now());
}

Provenance RunRecorder::snapshot() const {
  std::lock_guard<std::mutex> lock(impl_->m);
  const auto now = Impl::Clock::now();
  Provenance p = impl_->p;
  p.threads = int(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
  auto ms = [](Impl::Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); };
  for (const auto& [name, d] : impl_->closed) {
    auto dd = d;
    if (name == impl_->open) dd += now - impl_->open_since;
    p.stages.push_back({name, ms(dd)});
  }
  if (!impl_->open.empty() && std::none_of(impl_->closed.begin(), impl_->closed.end(),
                                           [&](const auto& s) { return s.first == impl_->open; }))
    p.stages.push_back({impl_->open, ms(now - impl_->open_since)});
  p.wall_ms = ms(now - impl_->start);
  return p;
}

namespace internal {

nlohmann::ordered_json provenance_json(const Provenance& p) {
  using ojson = nlohmann::ordered_json;
  ojson j = ojson::object();
  j["osteomap"] = {{"version", p.build.version},
                   {"project_version", p.build.project_version},
                   {"git_describe", p.build.git_describe},
                   {"compiler", p.build.compiler},
                   {"build_type", p.build.build_type}};
  j["command"] = p.command;
  j["argv"] = p.invocation.argv;
  ojson opts = ojson::object();
  for (const auto& [k, v] : p.invocation.options) opts[k] = v;
  j["options"] = opts;
  ojson job = ojson::object();
  for (const auto& [k, v] : p.job) job[k] = v;
  j["job"] = job;
  auto file_json = [](const InputFile& f) {
    ojson o = ojson::object();
    if (!f.role.empty()) o["role"] = f.role;
    o["path"] = f.path;
    o["size_bytes"] = f.size_bytes;
    o["sha256"] = f.sha256;
    if (!f.error.empty()) o["error"] = f.error;
    return o;
  };
  ojson inputs = ojson::array();
  for (const auto& f : p.inputs) {
    ojson o = file_json(f);
    if (f.directory) {
      o["directory"] = true;
      ojson files = ojson::array();
      for (const auto& m : f.files) files.push_back(file_json(m));
      o["files"] = files;
    }
    inputs.push_back(o);
  }
  j["inputs"] = inputs;
  j["threads"] = p.threads;
  j["threads_option"] = p.invocation.threads_option;
  j["start_utc"] = p.start_utc;
  j["host_os"] = p.host_os;
  ojson stages = ojson::object();
  for (const auto& s : p.stages) stages[s.stage] = s.ms;
  j["stages_ms"] = stages;
  j["wall_ms"] = p.wall_ms;
  return j;
}

}  // namespace internal

}  // namespace osteomap::io
