// The bridge's shared token, as the commands that serve or use a bridge read it.
#pragma once

#include <string>

namespace plumb::cli {

// The token from `token_file` if given, else from $PLUMB_BRIDGE_TOKEN, else "" (no token:
// loopback only). Trailing newlines and blanks are dropped. Throws io::InputError if the file
// cannot be read and CommandError if the token is longer than the bridge protocol's 255 bytes.
std::string read_bridge_token(const std::string& token_file);

}  // namespace plumb::cli
