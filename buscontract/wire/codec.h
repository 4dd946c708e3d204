/* A DBC message's signals packed into and read out of a payload, and its E2E checksum (CRC-8/AUTOSAR over data id
 * and payload), in plain C: the compiled form of buscontract/codec.py's generated functions and buscontract/e2e.py,
 * which stay the readable reference the C is held to. Values are doubles; whatever the C does not take on exactly
 * as the reference would (an error, a value it cannot represent) it reports, and the caller defers to the
 * reference. */
#ifndef BUSCONTRACT_CODEC_H
#define BUSCONTRACT_CODEC_H

#include <stddef.h>
#include <stdint.h>

typedef enum { CONVERSION_IDENTITY, CONVERSION_INTEGER, CONVERSION_LINEAR } Conversion;

#define EXACT_INTEGERS 9007199254740992.0 /* 2^53: doubles hold every integer up to here */

typedef struct {
    int big_space;      /* bits counted in int.from_bytes(data, "big") instead of "little" */
    int shift, length;  /* bit position in that space, width 1..64 */
    int is_signed, is_float;
    Conversion conversion;
    double scale, offset;
    double low, high;   /* encode window: strict (range with cantools' tolerance) or clamp limits */
    int clamp;          /* 0: outside [low, high] defers (the reference raises, or takes a value-table entry) */
} SignalSpec;

/* Why the C left a call to the reference (CODEC_OK when it did not). */
typedef enum { CODEC_OK, CODEC_DEFER } CodecOutcome;

/* Encode physical values (one per signal) into payload[length]. */
CodecOutcome codec_encode(const SignalSpec *signals, size_t count, size_t length, const double *values,
                          uint8_t *payload);

/* Encode raw values (ints as doubles exact to 2^53, floats' values for float signals). */
CodecOutcome codec_encode_raw(const SignalSpec *signals, size_t count, size_t length, const double *raws,
                              uint8_t *payload);

/* A signal's raw bits from a payload of `length` bytes (sign not applied). */
uint64_t codec_raw_bits(const SignalSpec *signal, const uint8_t *payload, size_t length);

/* The raw value as a signed integer (two's complement applied for signed signals). */
int64_t codec_signed_raw(const SignalSpec *signal, uint64_t bits);

/* One decoded value as the reference computes it: an integer (its Python type is int) or a double. */
typedef struct {
    enum { DECODED_SIGNED, DECODED_UNSIGNED, DECODED_DOUBLE } kind;
    int64_t signed_value;
    uint64_t unsigned_value;
    double double_value;
} DecodedValue;

/* A signal's raw (physical = 0) or physical value from a payload of `length` bytes; CODEC_DEFER where the C does
 * not take it on (an integer conversion that overflows). */
CodecOutcome codec_decode_value(const SignalSpec *signal, const uint8_t *payload, size_t length, int physical,
                                DecodedValue *out);

/* The same as a double, as Python's float() of it (what a plant input takes). */
CodecOutcome codec_decode_double(const SignalSpec *signal, const uint8_t *payload, size_t length, double *out);

/* CRC-8/AUTOSAR register after `data` (no final XOR); the table is built on first use. */
uint8_t crc8_register(uint8_t reg, const uint8_t *data, size_t length);

/* The checksum a frame should carry: over the data id's register, the payload without byte crc_byte. */
uint8_t e2e_checksum(uint8_t data_id_register, const uint8_t *payload, size_t length, size_t crc_byte);

/* A received frame's length and checksum, as E2EChecker.check tests them (the counter's sequence is the caller's). */
typedef enum { E2E_OK, E2E_CORRUPTED, E2E_WRONG_LENGTH } E2EStatus;

/* The frame's status against a message of `length` bytes (crc_byte, counter_index -1: none); for an E2E_OK frame
 * *counter is its counter's raw value, or -1 without one. */
E2EStatus e2e_check(const SignalSpec *signals, int counter_index, int crc_byte, uint8_t data_id_register,
                    size_t length, const uint8_t *payload, size_t payload_length, long *counter);

#endif
