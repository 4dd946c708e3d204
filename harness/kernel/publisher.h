/* The plant-side sensor publisher of harness/bus/plant_nodes.py (SensorPublisher) in plain C: each message due at
 * its DBC cycle is encoded from the measured channels with its E2E counter and CRC-8 (codec.c) into a bus frame.
 * What the C does not take on (a dropout's not-available raw values, a value the codec defers) it reports, and
 * the caller encodes that frame with the Python reference. */
#ifndef HARNESS_PUBLISHER_H
#define HARNESS_PUBLISHER_H

#include <stddef.h>
#include <stdint.h>

#include "bus.h"
#include "codec.h"

#define PUBLISHER_MAX_SIGNALS 512 /* 64 bytes hold at most 512 one-bit signals */

typedef struct {
    uint32_t id;
    unsigned flags;
    uint8_t length;
    int64_t cycle_ns, offset_ns;
    size_t *sources;            /* the measured channel of each data signal, in codec order */
    size_t n_sources;
    SignalSpec *signals;        /* every signal of the message, counter and checksum included */
    size_t n_signals;
    int counter_index, crc_index, crc_byte;   /* -1: none */
    uint8_t data_id_register;
    unsigned counter;           /* the next frame's E2E counter */
} PublishedMessage;

typedef enum { PUBLISH_OK, PUBLISH_DEFER } PublishOutcome;

/* True if the message has a frame due at now_ns (now − offset a multiple of the cycle). */
int published_due(const PublishedMessage *message, int64_t now_ns);

/* The message's frame from `measured` with its current counter (not advanced); PUBLISH_DEFER for a NaN (dropout)
 * or a value the codec defers. */
PublishOutcome published_encode(const PublishedMessage *message, const double *measured, BusFrame *frame);

/* A frame of raw values (SYNC: counter and time) with no E2E; PUBLISH_DEFER where the codec defers. */
PublishOutcome raw_frame(uint32_t id, unsigned flags, const SignalSpec *signals, size_t count, size_t length,
                         const double *raws, BusFrame *frame);

#endif
