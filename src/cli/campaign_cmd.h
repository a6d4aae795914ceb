// Shared by campaign_cmd.cc (`plumb campaign ...`) and pointing_campaign_cmd.cc (`plumb
// pointing campaign`): the options of a campaign run and the function that runs one.
#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>

namespace plumb::cli {

struct CampaignCliOptions {
  std::string kind;  // sphere | circles | pointing | slew
  std::string connect;
  std::string token;
  std::string sim;
  std::string truth;  // with --connect: the truth file of plumb sim --scene (campaign/truth_file.h)
  double speed = 20;
  uint64_t seed = 1;
  uint64_t units_seed = 7;
  std::string motors;
  std::string sensors;
  std::string out;
  int points = 0;
  int level = 0;
  int steps = 36;
  int bin = 400;
  int positions = 23;
  double latitude_deg = 47.5;
  double min_alt_deg = 20;
  int astrometry = 30;
  double track_s = 20;
  double slew_deg_s = 3;
  std::string order = "tour";  // sphere: tour (short moves, campaign::sphere_tour) | mesh
  int poll_us = 1000;          // pause between polls of the motors and of the bins
  bool no_overlap = false;     // measure and write one step after the other
};

// --connect/--sim/--motors/--sensors/--out/--bin and the simulation options.
void add_campaign_options(CLI::App* app, CampaignCliOptions& o);
// Runs the campaign; the exit code (2: stopped, resumable).
int run_campaign_cli(const CampaignCliOptions& o);

}  // namespace plumb::cli
