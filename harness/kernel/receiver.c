/* Command frames checked and applied as E2EChecker.check and ActuatorReceiver._apply do. */
#include "receiver.h"

#define COUNTER_MODULO 16
#define MAX_TARGETS 512

CheckStatus accepted_check(AcceptedMessage *m, const uint8_t *data, size_t length, unsigned *lost) {
    *lost = 0;
    long raw_counter;
    switch (e2e_check(m->signals, m->counter_index, m->crc_byte, m->data_id_register, m->length, data, length,
                      &raw_counter)) {
    case E2E_WRONG_LENGTH: return CHECK_WRONG_LENGTH;
    case E2E_CORRUPTED: return CHECK_CORRUPTED;
    case E2E_OK: break;
    }
    if (raw_counter < 0) return CHECK_OK;
    unsigned counter = (unsigned)raw_counter;
    int had_last = m->has_last;
    unsigned previous = m->last_counter;
    m->has_last = 1;
    m->last_counter = counter;
    if (!had_last) return CHECK_OK;
    unsigned gap = (counter + COUNTER_MODULO - previous) % COUNTER_MODULO;
    if (gap == 0) return CHECK_FROZEN;
    if (gap == 1) return CHECK_OK;
    *lost = gap - 1;
    return CHECK_LOST;
}

CodecOutcome accepted_apply(const AcceptedMessage *m, const uint8_t *data, double *inputs) {
    double values[MAX_TARGETS];
    if (m->n_targets > MAX_TARGETS) return CODEC_DEFER;
    for (size_t k = 0; k < m->n_targets; k++) {
        if (codec_decode_double(&m->signals[m->positions[k]], data, m->length, &values[k]) != CODEC_OK)
            return CODEC_DEFER;
    }
    for (size_t k = 0; k < m->n_targets; k++) inputs[m->targets[k]] = values[k];
    return CODEC_OK;
}
