/* The noise generator of components/plant/noise.py: SplitMix64 seeding,
 * xoshiro256**, normal deviates by the polar method.  The same seed gives the
 * same stream, bit for bit, as the Python generator. */
#ifndef SLFM_RNG_H
#define SLFM_RNG_H

#include <stdint.h>

void rng_seed(uint64_t s[4], int64_t seed);
double rng_standard_normal(uint64_t s[4]);

#endif
