/* One seeded random stream as Python's random.Random draws it: MT19937 (the state handed over from
 * random.Random.getstate(), so the seeding stays Python's), random() from two 32-bit words, gauss() with its
 * cached second value. Plain C; the same libm as CPython's math module, so every draw is bit for bit Python's. */
#ifndef HARNESS_RANDOM_STREAM_H
#define HARNESS_RANDOM_STREAM_H

#include <stdint.h>

#define MT_WORDS 624

typedef struct {
    uint32_t state[MT_WORDS];
    int index;              /* the next word to temper; MT_WORDS: regenerate first */
    int has_gauss_next;
    double gauss_next;
} RandomStream;

/* random.Random.random(): a double in [0, 1) with 53 random bits. */
double random_stream_random(RandomStream *stream);

/* random.Random.gauss(mu, sigma). */
double random_stream_gauss(RandomStream *stream, double mu, double sigma);

#endif
