// Campaign speed (make bench): where the time of a sphere point goes, simulated and real, at
// a few speed factors of the in-process simulated observatory, and the gear travel of the
// sphere tour against the mesh's own order. Prints the figures measured; the machine's load
// changes them (docs/calibration.md, "Campaign time and accuracy in the demo").
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <string>

#include "campaign/local_observatory.h"
#include "campaign/runner.h"
#include "rig/mesh.h"

namespace {

using namespace plumb;
using namespace plumb::campaign;

void travel() {
  const protocol::MotorConfig c = {3200, 300, 48000, 96000, 400, 0};
  for (int n : {1500, 5000}) {
    const auto mesh = rig::fibonacci_sphere(n);
    const double given = plan_travel_steps(sphere_plan(mesh, {21, 22}, {c, c}));
    const double tour = plan_travel_steps(sphere_plan(mesh, {21, 22}, {c, c}, true));
    const double deg = 360.0 / protocol::motor_steps_per_output_rev(c);
    std::printf("travel, %d Fibonacci points: mesh order %.1f deg per move, tour %.1f (x%.1f)\n", n,
                given * deg / (n - 1), tour * deg / (n - 1), given / tour);
  }
}

void speed(double factor, size_t points, bool tour, bool overlap, int poll_us) {
  SceneOptions s;
  s.kind = "rig2";
  s.motors = {21, 22};
  s.sensors = {11, 12};
  s.bin_samples = 400;
  auto obs = LocalObservatory::start(s, factor);
  if (!obs.ok()) {
    std::printf("speed %.0fx: %s\n", factor, obs.status().message().c_str());
    return;
  }
  Link link(obs.value()->client());
  std::vector<protocol::MotorConfig> configs;
  for (uint8_t m : s.motors) {
    auto c = link.motor_config(m);
    if (!c.ok()) {
      std::printf("speed %.0fx: %s\n", factor, c.status().message().c_str());
      return;
    }
    configs.push_back(c.value());
  }
  const Plan plan = sphere_plan(rig::fibonacci_sphere(points), s.motors, configs, tour);
  const auto dir =
      std::filesystem::temp_directory_path() / ("plumb-campaign-bench-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  CampaignOptions o;
  o.sensors = s.sensors;
  o.stem = (dir / "sphere").string();
  o.bin_samples = 400;
  o.overlap = overlap;
  o.poll_us = poll_us;
  LocalObservatory* lo = obs.value().get();
  o.sim_clock = [lo] { return lo->sim_time_s(); };
  auto r = run_campaign(link, plan, o);
  std::filesystem::remove_all(dir);
  const char* how =
      tour ? (overlap ? "tour+overlap" : "tour") : (overlap ? "mesh+overlap" : "mesh");
  if (!r.ok()) {
    std::printf("speed %4.0fx %-13s: failed: %s\n", factor, how, r.status().message().c_str());
    return;
  }
  const CampaignTiming& t = r->timing;
  const double n = static_cast<double>(r->steps_done_now);
  std::printf(
      "speed %4.0fx %-13s poll %4d us: per point simulated %.3f s (move %.3f, settle %.3f, bin "
      "%.3f), real %.4f s; %.1f requests, %llu repeated, %llu sync-starts repeated\n",
      factor, how, poll_us, t.total.sim_s / n, t.move.sim_s / n, t.settle.sim_s / n,
      t.bin.sim_s / n, t.total.real_s / n, static_cast<double>(t.calls) / n,
      static_cast<unsigned long long>(t.retries), static_cast<unsigned long long>(t.resyncs));
}

}  // namespace

int main() {
  travel();
  // 150 points of 400-sample bins (0.5 s) on the two-axis rig, sensors 11 and 12.
  speed(20, 150, false, false, 5000);  // about the runner before the tour and the overlap
  for (double f : {20.0, 50.0, 100.0}) speed(f, 150, true, true, 1000);
  return 0;
}
