// Timing marks: where the time of one bus transaction goes, for benchmarks and debugging.
//
// The acquisition chain (DAQ -> bridge -> bus -> node -> bus -> bridge -> DAQ -> storage) stamps
// a steady-clock time at each hand-off when marks are enabled; when the DAQ sends its next
// request the previous transaction is closed and each interval is added to a running sum.
// Marks are process-wide, so they are meaningful only with everything in one process (the
// benchmarks' SimRig) and one transaction at a time (one node, one DAQ). Disabled (the
// default) a mark costs one relaxed atomic load.
//
//   timing::enable(true);
//   ... run one DAQ against one node ...
//   timing::Breakdown b = timing::breakdown();   // mean milliseconds per interval
#pragma once

#include <array>
#include <cstdint>
#include <string>

namespace plumb::bus::timing {

enum Mark : int {
  kClientSend,        // the DAQ hands its download request to the client
  kBridgeStart,       // the bridge's bus thread starts the transaction
  kBridgeSent,        // ... has written the request to the transport
  kRequestWireEnd,    // the request's last stop bit, on the simulated wire
  kRequestDelivered,  // the simulator handed the last request word to the nodes
  kReplyWireStart,    // the reply's first start bit, on the simulated wire
  kReplyFirstSent,    // the simulator wrote the reply's first word to the socket
  kReplyWireEnd,      // the reply's last stop bit, on the simulated wire
  kReplyLastSent,     // the simulator wrote the reply's last word to the socket
  kBridgeComplete,    // the bridge has the complete reply frame
  kBridgePosted,      // the bridge's network thread takes the answer
  kClientAnswer,      // the DAQ has the answer
  kClientStored,      // the DAQ has committed the bins
  kMarkCount
};

void enable(bool on);
bool enabled();
int64_t steady_ns();
// Stamps `m` now, or at `t_ns` (steady clock). kClientSend also closes the previous
// transaction.
void mark(Mark m);
void mark_at(Mark m, int64_t t_ns);

struct Breakdown {
  int64_t transactions = 0;
  // intervals[i] = mean time from mark i-1 to mark i, ms; intervals[0] = from kClientStored of
  // the previous transaction to kClientSend.
  std::array<double, kMarkCount> intervals_ms{};
  double send_to_stored_ms = 0;
};
Breakdown breakdown();
void reset();
// "from -> to" label of interval i.
std::string interval_name(int i);

}  // namespace plumb::bus::timing
