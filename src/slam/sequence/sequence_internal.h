#pragma once

// Helpers shared by the sequence readers; not part of the public API.

#include <filesystem>
#include <string>
#include <vector>

#include "slam/sequence/sequence.h"

namespace mcoo::sequence_internal {

// What the policy does with a frame whose camera is missing, as a message
// suffix: "; frame skipped", "; camera left empty", or "" under kFail.
std::string PolicySuffix(MissingImagePolicy policy);

// All lines of a text file, without line terminators ("\n" or "\r\n").
// Throws InputError naming the file when it cannot be read.
std::vector<std::string> ReadTextLines(const std::filesystem::path& path);

// `text` as a path: kept when absolute, else relative to `base`.
std::filesystem::path ResolvePath(const std::filesystem::path& base, const std::string& text);

// True for a regular file (no exceptions).
bool IsFile(const std::filesystem::path& path);
// True for a directory (no exceptions).
bool IsDirectory(const std::filesystem::path& path);

}  // namespace mcoo::sequence_internal
