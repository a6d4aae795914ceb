#include "cli/bridge_token.h"

#include <cstdlib>

#include "cli/command.h"
#include "io/csv.h"

namespace plumb::cli {

std::string read_bridge_token(const std::string& token_file) {
  std::string token;
  if (!token_file.empty()) {
    token = io::read_text_file(token_file);
  } else if (const char* env = std::getenv("PLUMB_BRIDGE_TOKEN")) {
    token = env;
  }
  while (!token.empty() && (token.back() == '\n' || token.back() == '\r' || token.back() == ' ')) {
    token.pop_back();
  }
  if (token.size() > 255) throw CommandError("the token is longer than 255 bytes");
  return token;
}

}  // namespace plumb::cli
