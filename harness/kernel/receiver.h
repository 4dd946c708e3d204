/* The plant-side actuator receiver of harness/bus/plant_nodes.py (ActuatorReceiver) in plain C: a command frame's
 * E2E check (length, CRC-8, rolling counter), as buscontract.e2e.E2EChecker makes it, and its decoded values
 * written into the plant's inputs. The command-timeout safe state and what is counted and logged stay with the
 * caller. */
#ifndef HARNESS_RECEIVER_H
#define HARNESS_RECEIVER_H

#include <stddef.h>
#include <stdint.h>

#include "codec.h"

typedef enum { CHECK_OK, CHECK_LOST, CHECK_FROZEN, CHECK_CORRUPTED, CHECK_WRONG_LENGTH } CheckStatus;

typedef struct {
    uint32_t id;
    uint8_t length;
    SignalSpec *signals;
    size_t n_signals;
    int counter_index, crc_byte;     /* -1: none */
    uint8_t data_id_register;
    int has_last;                    /* a counter seen since the start */
    unsigned last_counter;
    size_t *targets, *positions;     /* plant input <- decoded signal */
    size_t n_targets;
} AcceptedMessage;

/* The frame's status; *lost the frames missing before it (CHECK_LOST). Moves the counter state as the checker. */
CheckStatus accepted_check(AcceptedMessage *message, const uint8_t *data, size_t length, unsigned *lost);

/* The frame's values into inputs[targets]; CODEC_DEFER (nothing written) where a value has no exact double here. */
CodecOutcome accepted_apply(const AcceptedMessage *message, const uint8_t *data, double *inputs);

#endif
