/* Python's random.Random in C (CPython's _randommodule.c and Lib/random.py are the reference). */
#include "random_stream.h"

#include <math.h>

#define MT_SHIFT 397
#define MATRIX_A 0x9908b0dfU
#define UPPER_MASK 0x80000000U
#define LOWER_MASK 0x7fffffffU
#define TWO_PI (2.0 * 3.14159265358979323846)

static void regenerate(RandomStream *stream) {
    uint32_t *mt = stream->state;
    for (int k = 0; k < MT_WORDS; k++) {
        uint32_t y = (mt[k] & UPPER_MASK) | (mt[(k + 1) % MT_WORDS] & LOWER_MASK);
        mt[k] = mt[(k + MT_SHIFT) % MT_WORDS] ^ (y >> 1) ^ ((y & 1U) ? MATRIX_A : 0U);
    }
    stream->index = 0;
}

static uint32_t next_word(RandomStream *stream) {
    if (stream->index >= MT_WORDS) regenerate(stream);
    uint32_t y = stream->state[stream->index++];
    y ^= y >> 11;
    y ^= (y << 7) & 0x9d2c5680U;
    y ^= (y << 15) & 0xefc60000U;
    return y ^ (y >> 18);
}

double random_stream_random(RandomStream *stream) {
    uint32_t high = next_word(stream) >> 5, low = next_word(stream) >> 6;
    return (high * 67108864.0 + low) * (1.0 / 9007199254740992.0);
}

double random_stream_gauss(RandomStream *stream, double mu, double sigma) {
    double z;
    if (stream->has_gauss_next) {
        z = stream->gauss_next;
        stream->has_gauss_next = 0;
    } else {
        double angle = random_stream_random(stream) * TWO_PI;
        double radius = sqrt(-2.0 * log(1.0 - random_stream_random(stream)));
        z = cos(angle) * radius;
        stream->gauss_next = sin(angle) * radius;
        stream->has_gauss_next = 1;
    }
    return mu + z * sigma;
}
