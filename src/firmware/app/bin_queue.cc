#include "firmware/app/bin_queue.h"

namespace plumb {
namespace firmware {

void queue_reset(BinQueue* q, uint8_t capacity) {
  q->capacity = capacity;
  q->head = 0;
  q->count = 0;
  q->overflow_count = 0;
  q->overflow_pending = false;
}

bool queue_push(BinQueue* q, uint8_t* encoded) {
  if (q->count == q->capacity) {
    ++q->overflow_count;
    q->overflow_pending = true;
    return false;
  }
  if (q->overflow_pending) {
    encoded[protocol::kBinStatusOffset] |= protocol::kBinOverflow;  // low byte of the status
    q->overflow_pending = false;
  }
  uint8_t slot = static_cast<uint8_t>(q->head + q->count);
  if (slot >= q->capacity) slot = static_cast<uint8_t>(slot - q->capacity);
  for (uint8_t i = 0; i < protocol::kBinSize; ++i) q->data[slot][i] = encoded[i];
  ++q->count;
  return true;
}

const uint8_t* queue_at(const BinQueue* q, uint8_t i) {
  uint8_t slot = static_cast<uint8_t>(q->head + i);
  if (slot >= q->capacity) slot = static_cast<uint8_t>(slot - q->capacity);
  return q->data[slot];
}

uint16_t queue_seq_at(const BinQueue* q, uint8_t i) { return protocol::get_u16(queue_at(q, i)); }

void queue_release_before(BinQueue* q, uint16_t cursor) {
  while (q->count > 0 && protocol::seq_before(queue_seq_at(q, 0), cursor)) {
    q->head = static_cast<uint8_t>(q->head + 1 == q->capacity ? 0 : q->head + 1);
    --q->count;
  }
}

}  // namespace firmware
}  // namespace plumb
