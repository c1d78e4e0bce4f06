#pragma once
// Small file helpers shared by the image writers and the capture loaders: whitespace-separated text tables with
// messages that name the file and the line, and atomic replacement of a file (write a temporary, then rename).
#include <torch/torch.h>

#include <cstdint>
#include <string>
#include <vector>

namespace den {

/// One non-blank line of a text file, trimmed of surrounding white space (and a Windows '\r').
struct TextLine {
  int64_t number = 0;  ///< 1-based line number in the file, for messages
  std::string text;
};

/// The non-blank lines of a text file, in order. Blank lines (a trailing newline, a gap) are skipped, so that
/// files which differ only in blank lines give the same rows. Throws c10::Error naming the path if it cannot
/// be opened.
std::vector<TextLine> read_text_lines(const std::string& path);

/// A table of numbers: one row per non-blank line, exactly `columns` values per row, separated by spaces, tabs
/// or commas. Returns [rows, columns] of `dtype` (float32 or float64; parsed in double). Every value must be a
/// finite number; a bad token, a wrong count or an empty file throws c10::Error naming the file, the line and
/// what was expected.
torch::Tensor read_numeric_table(const std::string& path, int64_t columns,
                                 torch::ScalarType dtype = torch::kFloat64);

/// True if `path` names an existing regular file.
bool is_regular_file(const std::string& path);

/// The file name's extension after its last '.', in lower case ("" if none): "EXR" and "exr" read alike.
std::string lower_extension(const std::string& path);

/// The temporary a writer fills before commit_file moves it over `path`: path + ".tmp" (same directory, so the
/// rename stays on one file system and is atomic).
std::string temporary_path(const std::string& path);

/// Make `temporary` durable (fsync), rename it over `path` (atomically replacing an existing file) and sync the
/// folder, so that neither a crash nor a power cut can leave a partial `path`. On failure the temporary is
/// removed and c10::Error names both paths and says that the previous `path` is left as it was.
void commit_file(const std::string& temporary, const std::string& path);

/// Write `bytes` to `path` atomically and durably: into temporary_path(path) with every write checked (a full
/// disk, ENOSPC, is an error, not a short file), then commit_file. On failure the temporary is removed, any
/// previous `path` is left whole, and c10::Error names the file, the system's reason and what was kept.
void write_file_atomically(const std::string& path, const std::string& bytes);

/// Remove `temporary` if it exists; never throws (for clean-up on an error path).
void discard_file(const std::string& temporary) noexcept;

}  // namespace den
