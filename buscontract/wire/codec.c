/* Signal packing with cantools' rounding (half to even) and strict or clamped ranges; CRC-8/AUTOSAR. */
#include "codec.h"

#include <math.h>
#include <string.h>

#define CRC8_POLY 0x2F
#define CRC8_XOR_OUT 0xFF

/* Python's round(): half to even, the default rounding mode; only for finite x with |x| < 2^63. */
static int round_to_raw(double x, int64_t *raw) {
    if (!isfinite(x) || fabs(x) >= 9223372036854775808.0) return 0;
    *raw = (int64_t)nearbyint(x);
    return 1;
}

/* cantools' LinearIntegerConversion.numeric_scaled_to_raw: divmod, exact when the remainder is 0. */
static int integer_raw(double value, double offset, double scale, int64_t *raw) {
    double shifted = value - offset;
    if (!isfinite(shifted) || fabs(shifted) > EXACT_INTEGERS) return 0;
    /* A zero remainder gives the exact integer quotient, which is shifted / scale here (|shifted| <= 2^53, the
     * scale an integer); otherwise the reference rounds shifted / scale: the same expression either way. */
    return round_to_raw(shifted / scale, raw);
}

static int64_t raw_min(const SignalSpec *s) { return s->is_signed ? -(INT64_C(1) << (s->length - 1)) : 0; }

static uint64_t field_mask(const SignalSpec *s) { return s->length >= 64 ? UINT64_MAX : (UINT64_C(1) << s->length) - 1; }

static int raw_in_range(const SignalSpec *s, int64_t raw) {
    if (s->length >= 64) return s->is_signed || raw >= 0;
    int64_t high = s->is_signed ? (INT64_C(1) << (s->length - 1)) - 1 : (INT64_C(1) << s->length) - 1;
    return raw >= raw_min(s) && raw <= high;
}

static void put_bits(const SignalSpec *s, uint64_t bits, uint8_t *payload, size_t length) {
    for (int i = 0; i < s->length; i++) {
        if (!((bits >> i) & 1)) continue;
        int position = s->shift + i;
        size_t byte = s->big_space ? length - 1 - (size_t)(position / 8) : (size_t)(position / 8);
        payload[byte] |= (uint8_t)(1u << (position % 8));
    }
}

uint64_t codec_raw_bits(const SignalSpec *s, const uint8_t *payload, size_t length) {
    uint64_t bits = 0;
    for (int i = 0; i < s->length; i++) {
        int position = s->shift + i;
        size_t byte = s->big_space ? length - 1 - (size_t)(position / 8) : (size_t)(position / 8);
        bits |= (uint64_t)((payload[byte] >> (position % 8)) & 1) << i;
    }
    return bits;
}

int64_t codec_signed_raw(const SignalSpec *s, uint64_t bits) {
    if (!s->is_signed || s->length >= 64) return (int64_t)bits;
    uint64_t sign = UINT64_C(1) << (s->length - 1);
    return (int64_t)(bits ^ sign) - (int64_t)sign;
}

/* The float signal's bits; 0 if the value does not fit (a finite double beyond float range). */
static int float_bits(const SignalSpec *s, double value, uint64_t *bits) {
    if (s->length == 64) {
        memcpy(bits, &value, sizeof value);
        return 1;
    }
    float narrow = (float)value;
    if (isinf(narrow) && !isinf(value)) return 0;
    uint32_t word;
    memcpy(&word, &narrow, sizeof word);
    *bits = word;
    return 1;
}

/* The physical value's raw bits, as the reference computes them; 0 to defer. */
static int physical_bits(const SignalSpec *s, double value, uint64_t *bits) {
    if (s->clamp) value = value < s->low ? s->low : value > s->high ? s->high : value;
    else if (!(s->low <= value && value <= s->high)) return 0; /* out of range, or a value-table entry */
    if (s->is_float) {
        double raw = value;
        if (s->conversion != CONVERSION_IDENTITY) raw = (s->offset != 0.0 ? value - s->offset : value) / s->scale;
        return float_bits(s, raw, bits);
    }
    int64_t raw;
    int ok = s->conversion == CONVERSION_IDENTITY ? round_to_raw(value, &raw)
             : s->conversion == CONVERSION_INTEGER ? integer_raw(value, s->offset, s->scale, &raw)
             : round_to_raw((s->offset != 0.0 ? value - s->offset : value) / s->scale, &raw);
    if (!ok || !raw_in_range(s, raw)) return 0; /* the reference raises, or its unmasked bits spill over */
    *bits = (uint64_t)raw & field_mask(s);
    return 1;
}

static int fits_payload(const SignalSpec *s, size_t length) { return (size_t)(s->shift + s->length) <= 8 * length; }

CodecOutcome codec_encode(const SignalSpec *signals, size_t count, size_t length, const double *values,
                          uint8_t *payload) {
    memset(payload, 0, length);
    for (size_t i = 0; i < count; i++) {
        uint64_t bits;
        if (!fits_payload(&signals[i], length) || !physical_bits(&signals[i], values[i], &bits)) return CODEC_DEFER;
        put_bits(&signals[i], bits, payload, length);
    }
    return CODEC_OK;
}

CodecOutcome codec_encode_raw(const SignalSpec *signals, size_t count, size_t length, const double *raws,
                              uint8_t *payload) {
    memset(payload, 0, length);
    for (size_t i = 0; i < count; i++) {
        const SignalSpec *s = &signals[i];
        uint64_t bits;
        if (!fits_payload(s, length)) return CODEC_DEFER;
        if (s->is_float) {
            if (!float_bits(s, raws[i], &bits)) return CODEC_DEFER;
        } else {
            double raw = raws[i];
            if (raw != floor(raw) || fabs(raw) > EXACT_INTEGERS || !raw_in_range(s, (int64_t)raw)) return CODEC_DEFER;
            bits = (uint64_t)(int64_t)raw & field_mask(s);
        }
        put_bits(s, bits, payload, length);
    }
    return CODEC_OK;
}

static void crc8_table(uint8_t table[256]) {
    for (int byte = 0; byte < 256; byte++) {
        uint8_t reg = (uint8_t)byte;
        for (int bit = 0; bit < 8; bit++) reg = (uint8_t)((reg & 0x80) ? (reg << 1) ^ CRC8_POLY : reg << 1);
        table[byte] = reg;
    }
}

uint8_t crc8_register(uint8_t reg, const uint8_t *data, size_t length) {
    static uint8_t table[256];
    static int ready;
    if (!ready) { /* a constant table, filled once; the same bytes whichever caller comes first */
        crc8_table(table);
        ready = 1;
    }
    for (size_t i = 0; i < length; i++) reg = table[reg ^ data[i]];
    return reg;
}

uint8_t e2e_checksum(uint8_t data_id_register, const uint8_t *payload, size_t length, size_t crc_byte) {
    uint8_t reg = crc8_register(data_id_register, payload, crc_byte);
    reg = crc8_register(reg, payload + crc_byte + 1, length - crc_byte - 1);
    return (uint8_t)(reg ^ CRC8_XOR_OUT);
}

E2EStatus e2e_check(const SignalSpec *signals, int counter_index, int crc_byte, uint8_t data_id_register,
                    size_t length, const uint8_t *payload, size_t payload_length, long *counter) {
    *counter = -1;
    if (payload_length != length) return E2E_WRONG_LENGTH;
    if (crc_byte >= 0 && payload[crc_byte] != e2e_checksum(data_id_register, payload, length, (size_t)crc_byte))
        return E2E_CORRUPTED;
    if (counter_index >= 0) *counter = (long)codec_raw_bits(&signals[counter_index], payload, length);
    return E2E_OK;
}

static double float_raw(const SignalSpec *s, uint64_t bits) {
    if (s->length == 64) {
        double raw;
        memcpy(&raw, &bits, sizeof raw);
        return raw;
    }
    uint32_t word = (uint32_t)bits;
    float narrow;
    memcpy(&narrow, &word, sizeof narrow);
    return narrow;
}

static void decoded_double(DecodedValue *out, double value) {
    out->kind = DECODED_DOUBLE;
    out->double_value = value;
}

CodecOutcome codec_decode_value(const SignalSpec *s, const uint8_t *payload, size_t length, int physical,
                                DecodedValue *out) {
    uint64_t bits = codec_raw_bits(s, payload, length);
    if (s->is_float) {
        double raw = float_raw(s, bits);
        decoded_double(out, !physical || s->conversion == CONVERSION_IDENTITY ? raw : raw * s->scale + s->offset);
        return CODEC_OK;
    }
    int unsigned_64 = !s->is_signed && s->length == 64;
    int64_t raw = codec_signed_raw(s, bits);
    if (!physical || s->conversion == CONVERSION_IDENTITY) {
        out->kind = unsigned_64 ? DECODED_UNSIGNED : DECODED_SIGNED;
        out->unsigned_value = bits;
        out->signed_value = raw;
        return CODEC_OK;
    }
    if (s->conversion == CONVERSION_INTEGER) {
        int64_t scaled;
        if (unsigned_64 || __builtin_mul_overflow(raw, (int64_t)s->scale, &scaled)
            || __builtin_add_overflow(scaled, (int64_t)s->offset, &out->signed_value))
            return CODEC_DEFER;
        out->kind = DECODED_SIGNED;
        return CODEC_OK;
    }
    double as_double = unsigned_64 ? (double)bits : (double)raw;
    decoded_double(out, s->offset == 0.0 && s->scale > 0.0 ? as_double * s->scale : as_double * s->scale + s->offset);
    return CODEC_OK;
}

CodecOutcome codec_decode_double(const SignalSpec *s, const uint8_t *payload, size_t length, double *out) {
    DecodedValue value;
    if (codec_decode_value(s, payload, length, 1, &value) != CODEC_OK) return CODEC_DEFER;
    *out = value.kind == DECODED_SIGNED ? (double)value.signed_value
           : value.kind == DECODED_UNSIGNED ? (double)value.unsigned_value : value.double_value;
    return CODEC_OK;
}
