/* Due frames encoded as E2ESender.encode does (codec_type.c's protected_encode on doubles). */
#include "publisher.h"

#include <math.h>
#include <string.h>

int published_due(const PublishedMessage *message, int64_t now_ns) {
    return (now_ns - message->offset_ns) % message->cycle_ns == 0;
}

static void frame_header(uint32_t id, unsigned flags, size_t length, BusFrame *frame) {
    frame->id = id;
    frame->flags = flags;
    frame->length = (uint8_t)length;
    frame->dlc = (uint8_t)length;   /* as the frame-level API submits it: the payload's length */
}

PublishOutcome published_encode(const PublishedMessage *message, const double *measured, BusFrame *frame) {
    double values[PUBLISHER_MAX_SIGNALS];
    size_t next_data = 0;
    for (size_t i = 0; i < message->n_signals; i++) {
        int index = (int)i;
        if (index == message->counter_index) {
            values[i] = (double)message->counter;
        } else if (index == message->crc_index) {
            values[i] = 0.0;
        } else {
            double value = measured[message->sources[next_data++]];
            if (isnan(value)) return PUBLISH_DEFER;   /* dropout: the not-available raw value, in Python */
            values[i] = value;
        }
    }
    frame_header(message->id, message->flags, message->length, frame);
    if (codec_encode(message->signals, message->n_signals, message->length, values, frame->data) != CODEC_OK)
        return PUBLISH_DEFER;
    if (message->crc_byte >= 0)
        frame->data[message->crc_byte] = e2e_checksum(message->data_id_register, frame->data, message->length,
                                                      (size_t)message->crc_byte);
    return PUBLISH_OK;
}

PublishOutcome raw_frame(uint32_t id, unsigned flags, const SignalSpec *signals, size_t count, size_t length,
                         const double *raws, BusFrame *frame) {
    frame_header(id, flags, length, frame);
    return codec_encode_raw(signals, count, length, raws, frame->data) == CODEC_OK ? PUBLISH_OK : PUBLISH_DEFER;
}
