#pragma once
//! \file atomic_file.h
//! \brief No half-written output: every file osteomap writes goes to a temporary file in the destination
//! folder first and is renamed over the destination only once it is complete.
#include <functional>
#include <iosfwd>
#include <string>

namespace osteomap::io {

//! A temporary path beside `destination` (same folder, same extension, so writers that look at the
//! extension, like niftilib's ".nii.gz", behave the same). commit() renames it onto the destination; if
//! commit() is never called the temporary file is removed by the destructor.
class AtomicPath {
 public:
  explicit AtomicPath(std::string destination);
  ~AtomicPath();
  AtomicPath(const AtomicPath&) = delete;
  AtomicPath& operator=(const AtomicPath&) = delete;

  //! Where to write now.
  const std::string& temp() const { return temp_; }
  const std::string& destination() const { return destination_; }
  //! Renames the temporary file onto the destination. \throw IoError if the rename fails.
  void commit();

 private:
  std::string destination_;
  std::string temp_;
  bool committed_ = false;
};

//! Writes a file atomically through a binary std::ostream. \throw IoError naming the file on failure.
void write_file_atomically(const std::string& path, const std::function<void(std::ostream&)>& writer);

//! Creates the directory (and parents). \throw IoError naming it on failure.
void ensure_directory(const std::string& dir);

//! Extension of a path in lower case, with the ".gz" of ".nii.gz" kept: "a/B.NII.GZ" → ".nii.gz".
std::string lower_extension(const std::string& path);

}  // namespace osteomap::io
