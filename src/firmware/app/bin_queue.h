// The node's queue of completed bins: a ring buffer of encoded bins (protocol::kBinSize bytes
// each, already in wire order so a download streams straight out of it).
//
// When the queue is full a new bin is dropped, not the oldest: queued bins await the master's
// acknowledgement (the download cursor) and may be on the wire right now, so they are never
// overwritten. Drops are counted, and the next bin that is queued carries kBinOverflow. Bins
// leave the queue only when the master acknowledges them with a cursor past their seq.
#pragma once

#include <stdint.h>

#include "firmware/app/build_config.h"
#include "protocol/wire.h"

namespace plumb {
namespace firmware {

struct BinQueue {
  uint8_t data[kQueueBinsMax][protocol::kBinSize];
  uint8_t capacity;  // bins it holds, <= kQueueBinsMax (the target's kQueueBins on the AVR)
  uint8_t head;      // index of the oldest bin
  uint8_t count;     // bins queued
  uint16_t overflow_count;
  bool overflow_pending;  // a bin was dropped since the last one queued
};

void queue_reset(BinQueue* q, uint8_t capacity);
// Queues a copy of an encoded bin. Returns false (and counts the loss) when the queue is full.
// Sets kBinOverflow in the status of `encoded` (so in the copy too) when bins were lost since
// the last one queued.
bool queue_push(BinQueue* q, uint8_t* encoded);
// The i-th oldest queued bin (i < count), encoded.
const uint8_t* queue_at(const BinQueue* q, uint8_t i);
uint16_t queue_seq_at(const BinQueue* q, uint8_t i);
// Removes every queued bin whose seq precedes `cursor` (protocol::seq_before).
void queue_release_before(BinQueue* q, uint16_t cursor);

}  // namespace firmware
}  // namespace plumb
