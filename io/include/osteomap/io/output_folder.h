#pragma once
//! \file output_folder.h
//! \brief No partial output folder: a command writes its files into a temporary folder beside its output
//! folder and moves them into place only once every file is complete. A failure (an exception, SIGINT,
//! SIGTERM, SIGHUP) leaves the output folder as it was; a killed process (SIGKILL) leaves only a hidden
//! temporary folder `.<name>.osteomap-tmp-<pid>-<n>`, which the next command writing to the same folder
//! removes when its process is gone.
#include <string>
#include <vector>

namespace osteomap::io {

class OutputFolder {
 public:
  //! \param out_dir  the folder the command's outputs belong in (created on commit when absent)
  //! \param inputs   the command's input files: committing refuses to replace any of them
  //! \throw IoError when the temporary folder cannot be created
  OutputFolder(std::string out_dir, std::vector<std::string> inputs = {});
  ~OutputFolder();  //!< removes the temporary folder unless committed
  OutputFolder(const OutputFolder&) = delete;
  OutputFolder& operator=(const OutputFolder&) = delete;

  //! Where to write now (the temporary folder).
  const std::string& path() const { return temp_; }
  const std::string& destination() const { return out_; }

  //! Moves every file of the temporary folder to the same relative path under the destination (each one an
  //! atomic rename over any existing file of that name), then removes the temporary folder. When the
  //! destination does not exist yet, the whole folder is renamed in one step.
  //! \throw IoError when an output would replace one of the inputs (nothing is moved), or a move fails.
  void commit();

 private:
  std::string out_, temp_;
  std::vector<std::string> inputs_;
  bool committed_ = false;
};

}  // namespace osteomap::io
