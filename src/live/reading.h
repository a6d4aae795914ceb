// One sensor node's bin on its way into the live pipeline (live/pipeline.h): what a front end
// hands over (Bin), and the bin once calibrated (Reading).
//
//   live::Bin b = live::bin_from_protocol(wire_bin, node, t_end_s, t_err_s, received_s);
//   live::Reading r = live::calibrate(b, cal);   // r.calibrated_g, r.temp_c, r.norm_error
//
// Times are on whatever clock the front end uses, in seconds, as long as it uses one clock for
// all of them: `plumb daq` gives node time (the host's estimate of the bin's end times the
// simulator's speed, so that a bin period is n / ODR), indi_plumb its system clock.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <limits>

#include "protocol/wire.h"
#include "sensor/calibration.h"

namespace plumb::live {

struct Bin {
  int node = 0;      // bus address
  int64_t seq = -1;  // the node's bin number (wire or unwrapped); -1: unknown, every bin new
  // When the bin ended, s, and how well that is known: the end lies within t_s ± t_err_s.
  double t_s = 0;
  double t_err_s = 0;
  double received_s = 0;  // when the front end got it (same clock): starts the hour-bin wait
  double period_s = 0;    // the bin's length (same clock); 0: unknown
  Eigen::RowVector3d raw_g = Eigen::RowVector3d::Zero();  // bin mean, the node's nominal scale
  // Per-axis standard deviation of the bin's samples, g (the bin's own white noise is
  // spread_g / sqrt(samples)).
  Eigen::RowVector3d spread_g = Eigen::RowVector3d::Zero();
  int samples = 0;  // samples in the bin; 0: unknown (the model's noise alone is used)
  double temp_lo_c = std::numeric_limits<double>::quiet_NaN();  // below the chip; NaN: not read
  double temp_hi_c = std::numeric_limits<double>::quiet_NaN();  // above the chip; NaN: not read
};

// The wire bin's mean, spread and thermometers rebuilt exactly from its integer sums
// (protocol::bin_stats), its wire seq, n, and its period n / ODR (s of node time; 0 for an
// unknown ODR code). The times are the caller's.
Bin bin_from_protocol(const protocol::Bin& bin, int node, double t_s, double t_err_s,
                      double received_s);

struct Reading {
  Bin bin;
  Eigen::RowVector3d calibrated_g = Eigen::RowVector3d::Zero();  // units of local gravity
  // The chip temperature the calibration was applied at, °C: the mean of the two thermometers
  // (the chip sits between them, Sec. 3.3.2), the one that was read, or with neither the
  // calibration's own reference temperature.
  double temp_c = 0;
  double norm_error = 0;     // |calibrated| − 1: a calibration health figure
  double cal_fit_rms_g = 0;  // the calibration's own fit residual (its file's stats; 0: unknown)
  // Per-axis 1σ of the bin's mean, g: sqrt(|spread|² / (3 n)) (mount::bins_white_g); 0 when n
  // is unknown.
  double white_g = 0;
  // Inside the calibration's covered region (sensor::Calibration::covers; always true for a
  // calibration that records none, as a rig calibration): outside it no calibrating reading
  // was, and the reading must not be trusted silently (plumb daq's `covered` column).
  bool covered = true;
};

// sensor::Calibration::apply at the chip temperature above (Eq. 17 for the thermal term).
Reading calibrate(const Bin& bin, const sensor::Calibration& cal);

}  // namespace plumb::live
