// Output folders written as a whole: temporary folder, then moved into place.
#include "osteomap/io/output_folder.h"

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <set>

#include "osteomap/core/errors.h"

namespace osteomap::io {

namespace fs = std::filesystem;

namespace {

// Temporary folders alive in this process, removed by the signal handler (best effort: the handler then
// re-raises the signal with its default action).
std::mutex g_mutex;
std::set<std::string>* g_live = nullptr;

void on_signal(int sig) {
  if (g_live)
    for (const auto& p : *g_live) {
      std::error_code ec;
      fs::remove_all(p, ec);
    }
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

void install_handlers() {
  static std::once_flag once;
  std::call_once(once, [] {
    for (int sig : {SIGINT, SIGTERM, SIGHUP}) {
      struct sigaction old {};
      ::sigaction(sig, nullptr, &old);
      if (old.sa_handler == SIG_DFL) ::signal(sig, on_signal);
    }
  });
}

void track(const std::string& p, bool add) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (!g_live) g_live = new std::set<std::string>();
  if (add)
    g_live->insert(p);
  else
    g_live->erase(p);
}

//! Removes `.<name>.osteomap-tmp-<pid>-<n>` folders beside `out` whose process no longer exists.
void remove_stale(const fs::path& parent, const std::string& name) {
  std::error_code ec;
  if (!fs::is_directory(parent, ec)) return;
  const std::string prefix = "." + name + ".osteomap-tmp-";
  for (const auto& e : fs::directory_iterator(parent, ec)) {
    const std::string n = e.path().filename().string();
    if (n.rfind(prefix, 0) != 0) continue;
    const std::string rest = n.substr(prefix.size());
    const long pid = std::strtol(rest.c_str(), nullptr, 10);
    if (pid <= 0 || pid == long(::getpid())) continue;
    if (::kill(pid_t(pid), 0) == 0 || errno == EPERM) continue;  // still running
    fs::remove_all(e.path(), ec);
  }
}

std::string canonical_or_empty(const fs::path& p) {
  std::error_code ec;
  const fs::path c = fs::weakly_canonical(p, ec);
  return ec ? std::string() : c.string();
}

}  // namespace

OutputFolder::OutputFolder(std::string out_dir, std::vector<std::string> inputs)
    : out_(std::move(out_dir)), inputs_(std::move(inputs)) {
  static std::atomic<unsigned> counter{0};
  fs::path out = fs::path(out_).lexically_normal();
  if (out.filename().empty()) out = out.parent_path();  // "dir/" → "dir"
  const fs::path parent = out.has_parent_path() ? out.parent_path() : fs::path(".");
  const std::string name = out.filename().string();
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (ec || !fs::is_directory(parent))
    throw IoError(
        "cannot create the output's parent folder: " + (ec ? ec.message() : std::string("not a folder")),
        parent.string());
  remove_stale(parent, name);
  temp_ = (parent /
           ("." + name + ".osteomap-tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter++)))
              .string();
  install_handlers();
  track(temp_, true);
  fs::create_directory(temp_, ec);
  if (ec) {
    track(temp_, false);
    throw IoError("cannot create a temporary output folder: " + ec.message(), temp_);
  }
}

OutputFolder::~OutputFolder() {
  if (!committed_) {
    std::error_code ec;
    fs::remove_all(temp_, ec);
  }
  track(temp_, false);
}

void OutputFolder::commit() {
  std::error_code ec;
  // Refuse to replace an input: compare the canonical destination of every file with the inputs'.
  std::set<std::string> in;
  for (const auto& p : inputs_)
    if (!p.empty()) in.insert(canonical_or_empty(p));
  std::vector<fs::path> files;
  for (auto it = fs::recursive_directory_iterator(temp_, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec))
    if (it->is_regular_file()) files.push_back(fs::relative(it->path(), temp_));
  if (ec) throw IoError("cannot list the temporary output folder: " + ec.message(), temp_);
  for (const auto& rel : files) {
    const std::string dst = canonical_or_empty(fs::path(out_) / rel);
    if (!dst.empty() && in.count(dst))
      throw IoError("an output file would replace the input " + dst + "; choose another output folder", out_);
  }
  if (!fs::exists(out_, ec)) {
    fs::rename(temp_, out_, ec);
    if (!ec) {
      committed_ = true;
      return;
    }
  }
  if (fs::exists(out_) && !fs::is_directory(out_)) throw IoError("exists and is not a folder", out_);
  for (const auto& rel : files) {
    const fs::path dst = fs::path(out_) / rel;
    fs::create_directories(dst.parent_path(), ec);
    if (ec) throw IoError("cannot create the folder: " + ec.message(), dst.parent_path().string());
    fs::rename(fs::path(temp_) / rel, dst, ec);
    if (ec) throw IoError("cannot move the finished file into place: " + ec.message(), dst.string());
  }
  fs::remove_all(temp_, ec);
  committed_ = true;
}

}  // namespace osteomap::io
