#include "cli/command.h"

int main(int argc, char** argv) { return plumb::cli::run_main(argc, argv); }
