/* Fixed-point helpers shared by the fixed-build kernels: rounding shifts and saturation. */
#ifndef AEROCTL_CORE_Q_H
#define AEROCTL_CORE_Q_H

#include <math.h>
#include <stdint.h>
#include <string.h>

/* Saturating int64 add (no overflow UB). */
static inline int64_t q_add_sat64(int64_t a, int64_t b)
{
    if (b > 0 && a > INT64_MAX - b) return INT64_MAX;
    if (b < 0 && a < INT64_MIN - b) return INT64_MIN;
    return a + b;
}

/* Saturating int64 subtract: a - b without negating b (-INT64_MIN is undefined). */
static inline int64_t q_sub_sat64(int64_t a, int64_t b)
{
    if (b < 0 && a > INT64_MAX + b) return INT64_MAX;
    if (b > 0 && a < INT64_MIN + b) return INT64_MIN;
    return a - b;
}

static inline int32_t q_sat32(int64_t v)
{
    if (v > INT32_MAX) return INT32_MAX;
    if (v < INT32_MIN) return INT32_MIN;
    return (int32_t)v;
}

/* v * 2^-s rounded to nearest, ties away from zero, for s >= 0. Scaling: exact but for the one
 * rounding (<= 0.5 LSB of the result); computed on the magnitude so no implementation-defined
 * right shift of negative numbers is involved; INT64_MIN is handled (magnitude 2^63 fits u64). */
static inline int64_t q_rshift_round(int64_t v, int s)
{
    if (s <= 0) return v;
    if (s > 62) return 0;
    uint64_t m = v >= 0 ? (uint64_t)v : (uint64_t)(-(v + 1)) + 1u;
    m = (m + ((uint64_t)1 << (s - 1))) >> s;
    return v >= 0 ? (int64_t)m : -(int64_t)m;
}

/* q_sat32(q_rshift_round(v, s)) for 1 <= s <= 31 and |v| <= 2^63 - 2^31, in 32-bit operations
 * without a 64-bit shift (a bounded sum of products, see obs_fixed.c).
 * t = v + 2^(s-1) - [v < 0] (no overflow, computed in uint64, whose bits are t's two's
 * complement); the rounded value is floor(t / 2^s), which fits int32 exactly when
 * -2^(31+s) <= t < 2^(31+s), i.e. when the signed high word H of t has -2^(s-1) <= H < 2^(s-1):
 * (H + 2^(s-1)) mod 2^32 < 2^s. Then its bits are bits s..s+31 of t (floor division of a two's
 * complement number is its arithmetic shift, and for s <= 31 those bits lie inside the 64), taken
 * from the two words of t. Otherwise it saturates towards the sign of v (that of t). */
static inline int32_t q_round_sat32(int64_t v, int s)
{
    const uint32_t half = (uint32_t)1 << (s - 1);
    const uint64_t t = (uint64_t)v + (half - (uint32_t)(v < 0));
    const uint32_t th = (uint32_t)(t >> 32);
    if ((th + half) >> s) return v < 0 ? INT32_MIN : INT32_MAX;
    const uint32_t bits = ((uint32_t)t >> s) | (th << (32 - s));
    return bits <= (uint32_t)INT32_MAX ? (int32_t)bits : -(int32_t)(~bits) - 1;
}

/* Re-express v from Q(from) to Q(to). Scaling: to < from rounds (<= 0.5 LSB of Q(to));
 * to > from shifts left and saturates to +/-2^62 instead of overflowing. */
static inline int64_t q_rescale(int64_t v, int from, int to)
{
    if (to <= from) return q_rshift_round(v, from - to);
    int s = to - from;
    const int64_t lim = (int64_t)1 << 62;
    if (s >= 62) return v > 0 ? lim : (v < 0 ? -lim : 0);
    if (v > (lim >> s)) return lim;
    if (v < -(lim >> s)) return -lim;
    return v * ((int64_t)1 << s);
}

/* 2^e as a float. Scaling: exact; for -126 <= e <= 127 it is built from its bit pattern (no
 * libm call), outside that range it is ldexpf's value. */
static inline float q_pow2f(int e)
{
    if (e < -126 || e > 127) return ldexpf(1.0f, e);
    uint32_t bits = (uint32_t)(e + 127) << 23;
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

/* round(x * 2^frac), ties away from zero, saturated to int32 (NaN -> 0). Scaling: the multiply
 * by 2^frac is exact (or +/-inf on overflow, as ldexpf) and |x| 2^frac >= 2^31 saturates. The
 * rounding is roundf's without the libm call: below 2^31 the truncation t = (int32_t)v is exact,
 * v - t is the exact fractional part, and t moves one away from zero when that is >= 1/2. */
static inline int32_t q_from_float(float x, int frac)
{
    if (!(x == x)) return 0;
    float v = x * q_pow2f(frac);
    if (v >= 2147483648.0f) return INT32_MAX;
    if (v <= -2147483648.0f) return INT32_MIN;
    int32_t t = (int32_t)v;
    float r = v - (float)t;
    if (r >= 0.5f)
        t++;
    else if (r <= -0.5f)
        t--;
    return t;
}

#endif
